"""Hostile or broken FMU files: crafted here from our own FMUs, loaded in a subprocess (a bad .so may crash it).

Each class of defect gets one line naming the file and the problem (an ``IqvError``), nothing outside the
FMU's own extraction folder is read, written or loaded, every FMU loaded before the bad one is closed
(its extraction folder removed) and the working directory is left where it was.
"""

from __future__ import annotations

import re
import zipfile
from collections.abc import Callable
from pathlib import Path

import pytest
from assets.c_build import compile_shared
from assets.c_fmus import CS, build_test_fmu
from helpers import probe

PLANT_SO = "binaries/linux64/CrangerPlant.so"


def craft(src: Path, dst: Path, *, description: Callable[[str], str] | None = None,
          replace: dict[str, bytes] | None = None, add: tuple[tuple[str, bytes], ...] = (),
          stored: tuple[str, ...] = ()) -> Path:
    """A copy of the FMU ``src`` with its description edited, members replaced or added."""
    replace = replace or {}
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml" and description is not None:
                data = description(data.decode()).encode()
            data = replace.get(item.filename, data)
            kind = zipfile.ZIP_STORED if item.filename in stored else zipfile.ZIP_DEFLATED
            zout.writestr(zipfile.ZipInfo(item.filename, item.date_time), data, compress_type=kind)
        for name, data in add:
            zout.writestr(zipfile.ZipInfo(name), data)
    return dst


def flip_a_byte(fmu: Path, member: str) -> None:
    """Corrupt one byte in the middle of a STORED member's data (a CRC error on extraction)."""
    with zipfile.ZipFile(fmu) as z:
        info = z.getinfo(member)
    raw = bytearray(fmu.read_bytes())
    name_len = int.from_bytes(raw[info.header_offset + 26:info.header_offset + 28], "little")
    extra_len = int.from_bytes(raw[info.header_offset + 28:info.header_offset + 30], "little")
    start = info.header_offset + 30 + name_len + extra_len
    raw[start + info.compress_size // 2] ^= 0xFF
    fmu.write_bytes(bytes(raw))


def with_identifier(ident: str) -> Callable[[str], str]:
    return lambda text: text.replace('modelIdentifier="CrangerPlant"', f'modelIdentifier="{ident}"')


@pytest.fixture(scope="module")
def native_cs(tmp_path_factory) -> Path:
    """A native FMI 2.0 CS FMU (tests/assets): unlike a PythonFMU binary, its library unmaps when freed."""
    return build_test_fmu("lag", 2, (CS,), tmp_path_factory.mktemp("native"))


@pytest.fixture()
def loaded(fmus: Path, native_cs: Path) -> Callable[..., dict]:
    """A CoSimulation of two good FMUs and then ``bad``, in a subprocess; what the user saw and what was left."""

    def load(fmus: Path, bad: Path, tmp: Path, env: dict | None = None) -> dict:
        comps = {"controller": str(fmus / "bsiqv.fmu"), "filter": str(native_cs), "plant": str(bad)}
        res = probe("hostile_probe", "load", {"components": comps, "tmp": str(tmp), "env": env or {}})
        if res["kind"]:  # the good FMUs were closed: the native one's library is gone from the process
            assert not [m for m in res["mapped"] if m.endswith("/lag2.so")], res["mapped"]
        return res
    return load


def assert_one_clean_line(res: dict, bad: Path, *words: str) -> None:
    assert res["kind"] == "IqvError", res["message"]
    lines = res["message"].splitlines()
    assert len(lines) == 1 and bad.name in lines[0], res["message"]
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert res["cwd_unchanged"], res["cwd"]
    assert res["left_in_tmp"] == [], res["left_in_tmp"]  # the good FMUs were closed, their folders removed


@pytest.fixture(scope="module")
def marker_lib(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("marker") / "evil.so"
    return compile_shared(["hostile_marker.c"], out)


# -- identifiers and member paths ---------------------------------------------------------------------------
@pytest.mark.parametrize("ident", ["../../../../evil", "sub/evil", "evil-1"])
def test_a_model_identifier_that_is_no_c_identifier_is_refused_and_nothing_is_loaded(loaded, fmus, tmp_path, marker_lib,
                                                                                    ident):
    # tmp/extract/<folder>/binaries/linux64/../../../../evil.so is tmp/evil.so: outside the FMU's folder
    (tmp_path / "evil.so").write_bytes(marker_lib.read_bytes())
    bad = craft(fmus / "cranger.fmu", tmp_path / "bad.fmu", description=with_identifier(ident),
                add=((f"binaries/linux64/{ident}.so", marker_lib.read_bytes()),))
    marker = tmp_path / "LOADED"
    res = loaded(fmus, bad, tmp_path, {"IQV_HOSTILE_MARKER": str(marker)})
    assert not marker.exists(), "the host loaded a library named by a hostile modelIdentifier"
    # with '..' the member name that today's check wanted is refused first; otherwise the identifier
    assert_one_clean_line(res, bad, *(["'..' part"] if ".." in ident else ["modelIdentifier", repr(ident)]))


@pytest.mark.parametrize("member", ["resources/../../../../escaped.txt", "../escaped.txt", "resources/./x/../y"])
def test_member_paths_that_are_not_plain_relative_paths_are_refused_before_extraction(loaded, fmus, tmp_path, member):
    bad = craft(fmus / "cranger.fmu", tmp_path / "bad.fmu", add=((member, b"out of the folder\n"),))
    res = loaded(fmus, bad, tmp_path)
    assert_one_clean_line(res, bad, repr(member))
    assert not list(tmp_path.rglob("escaped.txt")) and not list(tmp_path.rglob("y"))


# -- size limits --------------------------------------------------------------------------------------------
def _padded(text: str, n_bytes: int) -> str:
    """``text`` with about ``n_bytes`` of small comments after the XML declaration (each a valid node)."""
    head, sep, tail = text.partition("?>")
    comment = "<!--" + " " * 92 + "-->\n"
    return head + sep + "\n" + comment * (n_bytes // len(comment)) + tail


def test_a_model_description_above_the_default_limit_is_refused_before_it_is_read(loaded, fmus, tmp_path):
    bad = craft(fmus / "cranger.fmu", tmp_path / "bad.fmu", description=lambda t: _padded(t, 70 * 2**20))
    assert bad.stat().st_size < 2 * 2**20  # a small file with a 70 MiB description
    res = loaded(fmus, bad, tmp_path)
    assert_one_clean_line(res, bad, "modelDescription.xml", "64 MiB", "IQV_FMU_MAX_DESCRIPTION_MB")


def test_the_description_limit_is_configurable(loaded, fmus, tmp_path):
    bad = craft(fmus / "cranger.fmu", tmp_path / "big.fmu", description=lambda t: _padded(t, 2 * 2**20))
    res = loaded(fmus, bad, tmp_path, {"IQV_FMU_MAX_DESCRIPTION_MB": "1.5"})
    assert_one_clean_line(res, bad, "modelDescription.xml", "1.5 MiB")
    ok = loaded(fmus, bad, tmp_path, {"IQV_FMU_MAX_DESCRIPTION_MB": "2.5"})
    assert ok["kind"] == "", ok["message"]


def _zip_bomb(fmus: Path, dst: Path, n_mib: int) -> Path:
    craft(fmus / "cranger.fmu", dst)
    with zipfile.ZipFile(dst, "a", zipfile.ZIP_DEFLATED) as z, z.open("resources/zeros.bin", "w",
                                                                      force_zip64=True) as f:
        block = bytes(2**20)
        for _ in range(n_mib):
            f.write(block)
    return dst


def test_extraction_is_refused_above_the_default_total_size_and_writes_nothing(loaded, fmus, tmp_path):
    bad = _zip_bomb(fmus, tmp_path / "bad.fmu", 1100)  # 1.1 GiB of zeros in about 1 MB
    assert bad.stat().st_size < 4 * 2**20
    res = loaded(fmus, bad, tmp_path)
    assert_one_clean_line(res, bad, "1024 MiB", "IQV_FMU_MAX_EXTRACTED_MB")


def test_the_extraction_limit_and_the_member_count_limit_are_configurable(loaded, fmus, tmp_path):
    bad = _zip_bomb(fmus, tmp_path / "bad.fmu", 40)
    res = loaded(fmus, bad, tmp_path, {"IQV_FMU_MAX_EXTRACTED_MB": "20"})
    assert_one_clean_line(res, bad, "20 MiB")
    many = craft(fmus / "cranger.fmu", tmp_path / "many.fmu",
                 add=tuple((f"resources/empty/{i}.txt", b"") for i in range(300)))
    n = len(zipfile.ZipFile(many).namelist())
    res = loaded(fmus, many, tmp_path, {"IQV_FMU_MAX_MEMBERS": "200"})
    assert_one_clean_line(res, many, f"{n} members", "limit of 200")
    res = loaded(fmus, many, tmp_path, {"IQV_FMU_MAX_MEMBERS": "400"})
    assert res["kind"] == "", res["message"]
    res = loaded(fmus, fmus / "cranger.fmu", tmp_path, {"IQV_FMU_MAX_EXTRACTED_MB": "lots"})
    assert res["kind"] == "IqvError" and "IQV_FMU_MAX_EXTRACTED_MB" in res["message"], res["message"]
    assert len(res["message"].splitlines()) == 1 and res["left_in_tmp"] == []


# -- corrupt files ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def symbolless_lib(tmp_path_factory) -> Path:
    return compile_shared(["no_fmi_symbols.c"], tmp_path_factory.mktemp("nosym") / "nosym.so")


@pytest.mark.parametrize("kind, words", [
    ("garbage_so", ("binaries/linux64/CrangerPlant.so", "not an ELF shared library")),
    ("symbolless_so", ("binaries/linux64/CrangerPlant.so", "fmi2")),
    ("crc_error", ("binaries/linux64/CrangerPlant.so", "CRC")),
    ("absolute_member", ("'/etc/iqv_absolute'",)),
    ("backslash_member", ("'resources\\\\evil.txt'",)),
    ("truncated_zip", ("not a zip archive",)),
])
def test_a_corrupt_fmu_gives_one_line_closes_what_was_loaded_and_leaves_the_cwd(loaded, fmus, tmp_path, symbolless_lib,
                                                                               kind, words):
    src, bad = fmus / "cranger.fmu", tmp_path / "bad.fmu"
    if kind == "garbage_so":
        craft(src, bad, replace={PLANT_SO: bytes(range(256)) * 64})
    elif kind == "symbolless_so":
        craft(src, bad, replace={PLANT_SO: symbolless_lib.read_bytes()})
    elif kind == "crc_error":
        craft(src, bad, stored=(PLANT_SO,))
        flip_a_byte(bad, PLANT_SO)
    elif kind == "absolute_member":
        craft(src, bad, add=(("/etc/iqv_absolute", b"x"),))
    elif kind == "backslash_member":
        craft(src, bad, add=(("resources\\evil.txt", b"x"),))
    elif kind == "truncated_zip":
        bad.write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    res = loaded(fmus, bad, tmp_path)
    assert_one_clean_line(res, bad, *words)
    assert not [m for m in res["mapped"] if "CrangerPlant.so" in m and "(deleted)" not in m], res["mapped"]


# -- XML ----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("doctype", [
    '<!DOCTYPE fmiModelDescription [<!ENTITY who "CrangerPlant">]>',
    '<!DOCTYPE fmiModelDescription SYSTEM "http://127.0.0.1:9/fmi.dtd">',
    '<!DOCTYPE fmiModelDescription [<!ENTITY secret SYSTEM "file:///etc/hostname">]>',
])
def test_a_description_with_a_dtd_or_entities_is_refused(loaded, fmus, tmp_path, doctype):
    def edit(text: str) -> str:
        head, sep, tail = text.partition("?>")
        if "ENTITY who" in doctype:
            tail = tail.replace('description="', 'description="&who; ', 1)
        if "ENTITY secret" in doctype:
            tail = tail.replace('description="', 'description="&secret; ', 1)
        return head + sep + "\n" + doctype + tail
    bad = craft(fmus / "cranger.fmu", tmp_path / "bad.fmu", description=edit)
    res = loaded(fmus, bad, tmp_path)
    assert_one_clean_line(res, bad, "DTD")
    assert re.search(r"modelDescription\.xml", res["message"])
