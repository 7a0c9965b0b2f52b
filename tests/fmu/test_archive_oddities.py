"""Zip oddities the format, FMPy and ``fmpy validate`` accept are accepted (a folder entry twice, a file twice byte for
byte); what could hide a second content stays refused (one name, two contents; a file that is also a folder)."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest
from helpers import run_cli

from orchestrator.errors import FmuError
from orchestrator.fmu.archive import FmuArchive


def copy_with(src: Path, dst: Path, extra: list[tuple[str, bytes]]) -> Path:
    """A copy of the FMU ``src`` with ``extra`` members appended (repeated names allowed, as CMake writes them)."""
    import warnings

    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout, \
            warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "Duplicate name": the point of the test
        for item in zin.infolist():
            zout.writestr(item, zin.read(item.filename))
        for name, data in extra:
            zout.writestr(zipfile.ZipInfo(name), data)
    return dst


def test_a_repeated_folder_entry_is_accepted_and_the_fmu_runs(fmus, tmp_path):
    # was: "member 'extra/' appears twice; refused" for the FMI 3 Roberts FMU as its own CMake build writes it
    from fmpy.validation import validate_fmu

    odd = copy_with(fmus / "cranger.fmu", tmp_path / "odd.fmu",
                    [("extra/", b""), ("extra/", b""), ("extra/notes.txt", b"a"), ("extra/notes.txt", b"a")])
    assert validate_fmu(str(odd)) == []
    archive = FmuArchive(odd)
    assert [m.filename for m in archive.members].count("extra/") == 1
    folder = archive.extract(tmp_path / "unpacked")
    assert (folder / "extra" / "notes.txt").read_bytes() == b"a"
    res = run_cli("-m", "orchestrator.cli", "cosim", "--plant", str(odd), "--t-final", "1", "--out",
                  str(tmp_path / "run"), "--no-plots", "-q")
    assert res.returncode == 0, res.stderr


@pytest.mark.parametrize("extra, words", [
    ([("extra/a.txt", b"one"), ("extra/a.txt", b"two")], "member 'extra/a.txt' appears twice with different contents"),
    ([("extra/a.txt", b"one"), ("extra/a.txt/", b"")], "'extra/a.txt' is both a file and a folder"),
    ([("modelDescription.xml", b"<fmiModelDescription/>")], "member 'modelDescription.xml' appears twice with "
                                                             "different contents"),
])
def test_one_name_with_two_contents_stays_refused(fmus, tmp_path, extra, words):
    bad = copy_with(fmus / "cranger.fmu", tmp_path / "bad.fmu", extra)
    with pytest.raises(FmuError, match="refused before extraction") as exc:
        FmuArchive(bad)
    assert words in str(exc.value) and len(str(exc.value).splitlines()) == 1
