"""iqv-build: idempotent, self-contained FMUs with unique names, and a rebuild when sources change."""

from __future__ import annotations

import zipfile
from xml.etree import ElementTree

from helpers import run_cli

from orchestrator.build.targets import TARGETS, build_one, expected_version, fmu_version, source_hash


def test_build_is_idempotent_and_force_rebuilds(tmp_path):
    path, built, _ = build_one(TARGETS["cranger"], tmp_path)
    assert built and fmu_version(path) == expected_version(TARGETS["cranger"])
    mtime = path.stat().st_mtime_ns
    path2, built2, _ = build_one(TARGETS["cranger"], tmp_path)
    assert path2 == path and not built2 and path.stat().st_mtime_ns == mtime
    _, built3, _ = build_one(TARGETS["cranger"], tmp_path, force=True)
    assert built3


def test_a_stale_or_broken_fmu_is_rebuilt(tmp_path):
    path, _, _ = build_one(TARGETS["cranger_sym"], tmp_path)
    path.write_bytes(b"truncated")
    _, built, _ = build_one(TARGETS["cranger_sym"], tmp_path)
    assert built and zipfile.is_zipfile(path)


def test_the_fmu_vendors_its_packages_under_the_hashed_name(tmp_path):
    path, _, _ = build_one(TARGETS["ropos_c1"], tmp_path)
    digest = source_hash(TARGETS["ropos_c1"])
    with zipfile.ZipFile(path) as z:
        names = set(z.namelist())
        module = z.read("resources/slavemodule.txt").decode().strip()
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
    assert module == f"iqv_ropos_c1_{digest}"
    assert f"resources/iqvlib_{digest}/plant_fmu/model.py" in names
    assert f"resources/iqvlib_{digest}/plant_fmu/data/ropos_c1.json" in names
    assert "binaries/linux64/RoposC1Plant.so" in names
    assert root.get("version") == f"0.1.0+{digest}"
    cs = root.find("CoSimulation")
    assert cs.get("canGetAndSetFMUstate") == "true" and cs.get("canSerializeFMUstate") == "true"


def test_the_hash_depends_on_the_sources(monkeypatch, tmp_path):
    import shutil

    import orchestrator.build.targets as b

    for d in ("plant_fmu", "orchestrator"):
        shutil.copytree(b.REPO_ROOT / d, tmp_path / d, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(b, "REPO_ROOT", tmp_path)
    before = source_hash(TARGETS["cranger"])
    assert before == source_hash(TARGETS["cranger"])
    model = tmp_path / "plant_fmu" / "model.py"
    model.write_text(model.read_text() + "\n# changed\n")
    assert source_hash(TARGETS["cranger"]) != before
    assert source_hash(TARGETS["ropos_c1"]) != source_hash(TARGETS["cranger"])


def test_cli_unknown_target_is_one_line(tmp_path):
    res = run_cli("-m", "orchestrator.cli", "build", "titanic", "--dest", str(tmp_path))
    assert res.returncode == 1   # a value that cannot be used: 1, as every command (2 is a malformed command line)
    assert res.stderr.strip().startswith("iqv-build: error: unknown FMU target(s) titanic")


def test_up_to_date_by_stat_stamp_then_by_hash(monkeypatch, tmp_path):
    # the stat stamp spares the content hash; any change of a source or of the FMU falls back to the hash
    import shutil

    import orchestrator.build.targets as b

    src = tmp_path / "src"
    for d in ("plant_fmu", "orchestrator"):
        shutil.copytree(b.REPO_ROOT / d, src / d, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(b, "REPO_ROOT", src)
    target = TARGETS["cranger"]
    path, built, _ = build_one(target, tmp_path / "fmus")
    assert built and b.is_up_to_date(target, path)
    hashed = []
    real_hash = b.source_hash
    monkeypatch.setattr(b, "source_hash", lambda t: hashed.append(t.name) or real_hash(t))
    assert b.is_up_to_date(target, path) and hashed == []          # stat stamp only
    model = src / "plant_fmu" / "model.py"
    text = model.read_text()
    model.write_text(text + "\n# changed\n")
    assert not b.is_up_to_date(target, path) and hashed == ["cranger"]
    model.write_text(text)                                          # same content, new mtime
    assert b.is_up_to_date(target, path) and hashed == ["cranger", "cranger"]
    assert b.is_up_to_date(target, path) and len(hashed) == 2      # the stamp was renewed
    path.write_bytes(path.read_bytes())                             # the FMU itself touched
    assert b.is_up_to_date(target, path) and len(hashed) == 3
