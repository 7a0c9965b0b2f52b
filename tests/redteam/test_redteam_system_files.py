"""Red team, files from elsewhere (issue 22): system files, .ssp archives, a campaign's manifest, a scheduler.

Each test failed on the code of issue 22 (f6d82aa):

* two components of one name in an OSP or SSD file are refused (was: merged, the later one ran);
* an OSP ``<InitialValue>`` or SSD ``<ssv:Parameter>`` without a name is one line (was: 41 lines);
* an ``.ssp`` whose SSD names ``../../x.fmu`` or an absolute path loads nothing from outside the archive;
* a system file larger than the README's limit (4 MiB) is refused (the code allowed 16 MiB);
* a tampered ``campaign.json`` is one line (was: AttributeError / RecursionError tracebacks, 24-36
  lines), read bounded (was: any size, 64 MiB read whole), and a FIFO there is refused (was: iqv-sweep
  blocked for good in open(), deaf to SIGTERM and Ctrl-C);
* ``--scheduler`` pointed at a TCP service that is not Dask is one line (was: 57 lines after 22 s).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import threading
import zipfile
from pathlib import Path

import pytest
from helpers import REPO
from redteam_util import assert_one_line, cosim_cmd, lines, run, sweep_cmd

from orchestrator.campaign import Campaign, make_factor
from orchestrator.campaign.folder import claim_folder
from orchestrator.errors import IqvError
from orchestrator.model.scenario import Scenario


@pytest.fixture(scope="module")
def written(tmp_path_factory, fmus):
    """The default scenario written as OSP + SSD files and as an .ssp archive, FMU paths made absolute."""
    from helpers import run_cli

    tmp = tmp_path_factory.mktemp("written")
    for target in ("sys", "sys.ssp"):
        res = run_cli("-m", "orchestrator.cli", "cosim", "--write-system", str(tmp / target), "--t-final", "1", "-q")
        assert res.returncode == 0, res.stderr
    texts = {}
    for name in ("OspSystemStructure.xml", "SystemStructure.ssd"):
        text = (tmp / "sys" / name).read_text()
        texts[name] = re.sub(r'source="([^"]+)"', lambda m: f'source="{(tmp / "sys" / m.group(1)).resolve()}"', text)
    return tmp, texts


def _run_system(tmp_path: Path, name: str, text: str):
    path = tmp_path / name
    path.write_text(text)
    return run(cosim_cmd("--system", str(path), "--t-final", "1", "--out", str(tmp_path / "o"), "--no-plots", "-q"),
               tmp_path, timeout=120)


# 1. what a system file says


def _duplicate(kind: str, text: str) -> str:
    if kind == "OSP":
        m = re.search(r'<Simulator name="controller" source="([^"]+)bsiqv.fmu">', text)
        return text.replace(m.group(0), f'<Simulator name="controller" source="{m.group(1)}gismc.fmu" />' + m.group(0))
    m = re.search(r'<ssd:Component name="controller".*?</ssd:Component>', text, re.S)
    return text.replace(m.group(0), m.group(0).replace("bsiqv.fmu", "gismc.fmu") + m.group(0))


@pytest.mark.parametrize("kind, name", [("OSP", "OspSystemStructure.xml"), ("SSD", "SystemStructure.ssd")])
def test_two_components_of_one_name_are_refused(written, tmp_path, kind, name):
    res = _run_system(tmp_path, name, _duplicate(kind, written[1][name]))
    # was: exit 0, GISMC silently dropped and BS-IQV run as "controller"
    assert_one_line(res, 1, "iqv-cosim: error: ", "controller", hide=tmp_path)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("kind, name", [("OSP InitialValue", "OspSystemStructure.xml"),
                                        ("SSD Parameter", "SystemStructure.ssd")])
def test_a_value_without_a_name_is_one_line(written, tmp_path, kind, name):
    text = written[1][name]
    text = text.replace('<InitialValue variable="m11">', "<InitialValue>", 1) if kind.startswith("OSP") else \
        re.sub(r'<ssv:Parameter name="[^"]+"', "<ssv:Parameter", text, count=1)
    res = _run_system(tmp_path, name, text)
    # was: 41 lines ending in "AttributeError: 'NoneType' object has no attribute 'lower'"
    assert_one_line(res, 1, "iqv-cosim: error: ")


def _stated_limit_mib() -> int:
    """The limit README states for a system file ("... system file is read only if ... at most N MiB")."""
    m = re.search(r"system file is read only if it is a regular UTF-8 file of at most (\d+) MiB",
                  " ".join((REPO / "README.md").read_text().split()))
    assert m, "README no longer states the system files' size limit"
    return int(m.group(1))


def test_a_system_file_beyond_the_stated_limit_is_refused(written, tmp_path):
    limit = _stated_limit_mib()
    text = written[1]["OspSystemStructure.xml"]
    text = text.replace("<StartTime>", "<!-- " + "x" * ((limit + 1) * 2**20) + " --><StartTime>", 1)
    res = _run_system(tmp_path, "OspSystemStructure.xml", text)
    # was: a 5 MiB file read and run (exit 0): the code's limit is 16 MiB, README says 4
    assert_one_line(res, 1, "iqv-cosim: error: ", f"{limit} MiB")


@pytest.mark.parametrize("source", ["../../x.fmu", "{abs}"])
def test_an_ssp_loads_no_fmu_from_outside_the_archive(fmus, written, tmp_path, source):
    outside = tmp_path / "x.fmu"          # the SSD sits in TMPDIR/iqv_ssp_*/, so ../../x.fmu is this file
    shutil.copy(fmus / "ropos_c1.fmu", outside)
    source = source.format(abs=outside)
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(written[0] / "sys.ssp") as src, zipfile.ZipFile(bad, "w") as z:
        for info in src.infolist():
            if info.filename == "SystemStructure.ssd":
                z.writestr(info.filename, src.read(info).decode().replace('source="resources/cranger.fmu"',
                                                                           f'source="{source}"'))
            elif info.filename != "resources/cranger.fmu":
                z.writestr(info, src.read(info))
    res = run(cosim_cmd("--system", str(bad), "--t-final", "1", "--out", str(tmp_path / "o"), "--no-plots", "-q"),
              tmp_path, timeout=120)
    manifest = tmp_path / "o" / "manifest.json"
    if manifest.exists():   # was: exit 0, the plant loaded from tmp_path/x.fmu (ROPOS C1 instead of nothing)
        loaded = json.loads(manifest.read_text())["fmus"]["plant"]["path"]
        assert loaded != str(outside), f"the plant was loaded from outside the archive: {loaded}"
    assert_one_line(res, 1, "iqv-cosim: error: ", "outside", hide=tmp_path)


# 2. a campaign folder's campaign.json


def _camp() -> Campaign:
    return Campaign(base=Scenario(t_final=1.0), factors=[make_factor("x0.psi", [0.0, 1.0])], engine="inprocess")


TAMPERED = {
    "a factor that is a number": '{"campaign": {"factors": [5]}}',
    "definition factors": '{"definition": {"factors": [1]}}',
    "definition base": '{"definition": {"base": 5}}',
    "campaign a string": '{"definition": {"engine": "x"}, "campaign": "y"}',
    "deeply nested": "[" * 100_000 + "]" * 100_000,
}


@pytest.mark.parametrize("what", TAMPERED)
def test_a_tampered_manifest_is_refused_in_one_line(fmus, tmp_path, what):
    out = tmp_path / "camp"
    out.mkdir()
    (out / "campaign.json").write_text(TAMPERED[what])
    (out / "cases.jsonl").write_text("")
    try:
        claim_folder(out, _camp())
    except IqvError as exc:                 # iqv-sweep prints an IqvError as its one line
        assert "campaign.json" in str(exc) and len(str(exc).splitlines()) == 1, str(exc)
    except Exception as exc:  # noqa: BLE001
        # was: AttributeError / RecursionError, i.e. a 24-36 line traceback from iqv-sweep
        pytest.fail(f"{type(exc).__name__} escapes (a traceback from iqv-sweep): {str(exc)[:200]}")


def test_a_tampered_manifest_is_one_line_from_iqv_sweep(fmus, tmp_path):
    out = tmp_path / "camp"
    out.mkdir()
    (out / "campaign.json").write_text(TAMPERED["deeply nested"])
    (out / "cases.jsonl").write_text("")
    res = run(sweep_cmd("--engine", "inprocess", "--t-final", "1", "--vary", "x0.psi=0,1", "--workers", "1",
                        "--out", str(out), "-q", "--no-plots"), tmp_path, timeout=120)
    assert_one_line(res, 1, "iqv-sweep: error: ", "campaign.json")     # was: 36 lines (RecursionError)


def test_a_huge_manifest_is_not_read_whole(fmus, tmp_path):
    out = tmp_path / "camp"
    out.mkdir()
    (out / "campaign.json").write_text(json.dumps({"pad": "x" * (64 * 2**20)}))   # 64 MiB of valid JSON
    (out / "cases.jsonl").write_text("")
    # was: read whole (twice: the claim, then the run), taken for a manifest without a definition, and overwritten
    with pytest.raises(IqvError, match="campaign.json"):
        claim_folder(out, _camp())


def test_a_fifo_for_the_manifest_is_refused(fmus, tmp_path):
    out = tmp_path / "camp"
    out.mkdir()
    os.mkfifo(out / "campaign.json")
    (out / "cases.jsonl").write_text("")
    # was: claimed as a folder without a manifest; the run then blocked for good opening the FIFO to write
    # (wchan wait_for_partner), deaf to SIGTERM and SIGINT
    with pytest.raises(IqvError, match="campaign.json"):
        claim_folder(out, _camp())


# 3. --scheduler at something that is not a Dask scheduler


def test_a_scheduler_address_that_is_not_dask_is_one_line(fmus, tmp_path):
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(4)
    port = srv.getsockname()[1]
    held = []

    def serve() -> None:       # an HTTP service (Dask's own dashboard port looks like this)
        while True:
            try:
                conn, _ = srv.accept()
            except OSError:
                return
            conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")
            held.append(conn)

    threading.Thread(target=serve, daemon=True).start()
    try:
        res = run(sweep_cmd("--engine", "inprocess", "--t-final", "1", "--vary", "x0.psi=0,1", "--scheduler",
                            f"tcp://127.0.0.1:{port}", "--out", str(tmp_path / "o"), "-q", "--no-plots"),
                  tmp_path, timeout=90)
    finally:
        srv.close()
        for c in held:
            c.close()
    # was: 57 lines after 22 s ("Unable to allocate 3.07 EiB": the HTTP reply read as a frame length)
    assert_one_line(res, 1, "iqv-sweep: error: ", f"127.0.0.1:{port}")
    assert "Traceback" not in res.stderr, lines(res)[:3]
