"""An FMU file read safely: checked member names, size limits, a locked-down XML parser, bounded extraction.

An FMU is a zip archive written by somebody else.  Before anything is read or written:

* every member name must be a plain relative path (no absolute path, drive letter, backslash, ``.``,
  ``..``, empty part, control character or ``:``), so that nothing lands outside the FMU's own
  extraction folder; a name given twice is accepted only where it is harmless, as the zip format,
  FMPy and ``fmpy validate`` accept it: a folder entry repeated (CMake's archives of the Reference FMUs
  write ``extra/`` twice) or a file repeated byte for byte (extracted once); the same file name with
  two different contents, or a name that is both a file and a folder, is refused;
* the archive may hold at most ``max_members`` members whose declared sizes add up to at most
  ``max_extracted_bytes``, and ``modelDescription.xml`` may be at most ``max_description_bytes``;
  the extraction counts the bytes it actually writes as well, and stops at the same limit;
* a ``modelIdentifier`` must be a C identifier (FMI 2.0 section 2.2.1, FMI 3.0 section 2.4.1:
  letters, digits and ``_``, not starting with a digit), since it names the shared library that is
  loaded from ``binaries/<platform>/``;
* ``modelDescription.xml`` is parsed with entity expansion off, no network and no DTD loading, and a
  description that carries a DOCTYPE at all is refused (an FMU's description needs none);
* it may declare at most ``max_variables`` variables, counted while it is parsed (a 5 MB archive can
  declare 850,000 of them in a 64 MiB description, which FMPy then takes minutes and gigabytes to read,
  in every campaign worker again): the parse stops at the first one beyond the limit.

Every refusal is an :class:`~orchestrator.errors.FmuError` with one line naming the file and the problem.

The limits default to :data:`DEFAULT_LIMITS` and can be changed per process with the environment
variables ``IQV_FMU_MAX_DESCRIPTION_MB``, ``IQV_FMU_MAX_EXTRACTED_MB`` (MiB, decimals allowed),
``IQV_FMU_MAX_MEMBERS`` and ``IQV_FMU_MAX_VARIABLES`` (:meth:`ArchiveLimits.from_env`), or per call with an
:class:`ArchiveLimits`.
"""

from __future__ import annotations

import dataclasses
import os
import re
import shutil
import tempfile
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from lxml import etree

from ..errors import FmuError

__all__ = ["DEFAULT_LIMITS", "ArchiveLimits", "FmuArchive", "check_identifier", "parse_description",
           "parse_untrusted_xml"]

MIB = 2**20
_ENV = {"max_description_bytes": "IQV_FMU_MAX_DESCRIPTION_MB", "max_extracted_bytes": "IQV_FMU_MAX_EXTRACTED_MB",
        "max_members": "IQV_FMU_MAX_MEMBERS", "max_variables": "IQV_FMU_MAX_VARIABLES"}
_COUNTS = ("max_members", "max_variables")
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_FORBIDDEN_CHARS = re.compile(r"[\x00-\x1f\x7f:]")
_CHUNK = MIB


@dataclasses.dataclass(frozen=True)
class ArchiveLimits:
    """How much of an FMU file we are willing to read and write.

    Attributes
    ----------
    max_description_bytes : int
        Largest ``modelDescription.xml`` (default 64 MiB; large tool-exported FMUs have a few MiB).
    max_extracted_bytes : int
        Largest total size of all members, i.e. of the extraction folder (default 1024 MiB).
    max_members : int
        Most members (files and folders) in the archive (default 20,000).
    max_variables : int
        Most variables ``modelDescription.xml`` may declare (default 100,000; ours declare about 100, large
        tool-exported models some 10,000; FMPy reads about 8,000 a second into some 2.5 kB each).
    """

    max_description_bytes: int = 64 * MIB
    max_extracted_bytes: int = 1024 * MIB
    max_members: int = 20_000
    max_variables: int = 100_000

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None) -> ArchiveLimits:
        """The defaults, overridden by the environment variables of the module docstring (one line if malformed)."""
        environ = os.environ if environ is None else environ
        values: dict[str, int] = {}
        for field, var in _ENV.items():
            text = environ.get(var, "").strip()
            if not text:
                continue
            try:
                number = float(text)
            except ValueError:
                number = float("nan")
            if not (number > 0 and number < 2**53):
                raise FmuError(f"environment variable {var}={text!r}: expected a positive number"
                               + (" of MiB" if var.endswith("_MB") else ""))
            values[field] = int(number) if field in _COUNTS else int(number * MIB)
        return cls(**values)


DEFAULT_LIMITS = ArchiveLimits()


def _mib(n: int) -> str:
    return f"{n / MIB:.4g} MiB"


def check_identifier(path: Path | str, ident: str | None, interface: str) -> str:
    """``ident`` if it is a C identifier; otherwise :class:`FmuError` (it names the library that is loaded)."""
    if ident is None or not _IDENTIFIER.match(ident):
        raise FmuError(f"{path}: the {interface} modelIdentifier {ident!r} is not a C identifier "
                       "(letters, digits and '_', not starting with a digit), refused")
    return ident


def _member_problem(name: str) -> str | None:
    """Why ``name`` is not a plain relative member path (None if it is)."""
    if "\\" in name:
        return "has a backslash (FMU paths use forward slashes only)"
    if name.startswith("/"):
        return "is an absolute path"
    if _FORBIDDEN_CHARS.search(name):
        return "has a control character or ':' (a drive or device name)"
    parts = name[:-1].split("/") if name.endswith("/") else name.split("/")
    if any(p in ("", ".", "..") for p in parts):
        return "is not a plain relative path (an empty, '.' or '..' part)"
    return None


class FmuArchive:
    """An FMU's zip archive, its member list checked against the rules and ``limits`` on opening.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file.
    limits : ArchiveLimits, optional
        Default: :meth:`ArchiveLimits.from_env`.
    """

    def __init__(self, path: str | Path, limits: ArchiveLimits | None = None) -> None:
        self.path = Path(path)
        self.limits = limits if limits is not None else ArchiveLimits.from_env()
        if not self.path.is_file():
            raise FmuError(f"{self.path}: no such FMU file")
        try:
            with zipfile.ZipFile(self.path) as z:
                self.members = z.infolist()
        except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError) as exc:
            detail = "" if isinstance(exc, zipfile.BadZipFile) and "not a zip file" in str(exc) else \
                f": {_first_line(exc)}"
            raise FmuError(f"{self.path}: not an FMU (not a zip archive){detail}") from None
        self._check_members()

    def _check_members(self) -> None:
        lim = self.limits
        if len(self.members) > lim.max_members:
            raise FmuError(f"{self.path}: {len(self.members)} members, more than the limit of {lim.max_members} "
                           f"(set {_ENV['max_members']} to allow more)")
        seen: dict[str, zipfile.ZipInfo] = {}
        unique: list[zipfile.ZipInfo] = []
        repeated: list[tuple[zipfile.ZipInfo, zipfile.ZipInfo]] = []
        total = 0
        for info in self.members:
            problem = _member_problem(info.filename)
            if problem:
                raise FmuError(f"{self.path}: member {info.filename!r} {problem}; refused before extraction")
            first = seen.get(info.filename)
            if first is not None:
                if not _same_member(first, info):
                    raise FmuError(f"{self.path}: member {info.filename!r} appears twice with different contents; "
                                   "refused before extraction")
                if not info.is_dir():
                    repeated.append((first, info))
                continue  # a harmless repetition: extracted once
            seen[info.filename] = info
            unique.append(info)
            total += info.file_size
        files = {n for n, i in seen.items() if not i.is_dir()}
        clash = sorted(n.rstrip("/") for n, i in seen.items() if i.is_dir() and n.rstrip("/") in files)
        if clash:
            raise FmuError(f"{self.path}: {clash[0]!r} is both a file and a folder in the archive; refused before "
                           "extraction")
        if total > lim.max_extracted_bytes:
            raise FmuError(f"{self.path}: its members add up to {_mib(total)}, more than the limit of "
                           f"{_mib(lim.max_extracted_bytes)} (set {_ENV['max_extracted_bytes']} to allow more)")
        self._check_repeated(repeated)
        self.names = set(seen)
        self.members = unique

    def _check_repeated(self, pairs: list[tuple[zipfile.ZipInfo, zipfile.ZipInfo]]) -> None:
        """A file given twice must be the same bytes twice (a CRC can be forged); larger than 16 MiB, refused."""
        for a, b in pairs:
            same = a.file_size <= 16 * MIB
            if same:
                try:
                    with zipfile.ZipFile(self.path) as z:
                        same = z.read(a) == z.read(b)
                except (zipfile.BadZipFile, OSError, EOFError, zlib.error, NotImplementedError, RuntimeError) as exc:
                    raise FmuError(f"{self.path}: corrupt member {a.filename!r}: {_first_line(exc)}") from None
            if not same:
                raise FmuError(f"{self.path}: member {a.filename!r} appears twice with different contents; refused "
                               "before extraction")

    def read_description(self) -> bytes:
        """The bytes of ``modelDescription.xml``, at most ``max_description_bytes`` of them."""
        limit = self.limits.max_description_bytes
        try:
            info = next(i for i in self.members if i.filename == "modelDescription.xml")
        except StopIteration:
            raise FmuError(f"{self.path}: not an FMU (no modelDescription.xml)") from None
        too_big = FmuError(f"{self.path}: modelDescription.xml is larger than the limit of {_mib(limit)} "
                           f"(set {_ENV['max_description_bytes']} to allow more)")
        if info.file_size > limit:
            raise too_big
        try:
            with zipfile.ZipFile(self.path) as z, z.open(info) as f:
                data = f.read(limit + 1)
        except (zipfile.BadZipFile, OSError, EOFError, zlib.error, NotImplementedError, RuntimeError) as exc:
            raise FmuError(f"{self.path}: corrupt member 'modelDescription.xml': {_first_line(exc)}") from None
        if len(data) > limit:
            raise too_big
        return data

    def extract(self, dest: Path | None = None, platform_dir: str | None = None) -> Path:
        """Extract the members below ``dest`` (default: a new temporary folder); returns the folder.

        With ``platform_dir`` (e.g. ``linux64``) only what running needs: the binaries of that platform,
        not the others', and neither ``sources/`` nor ``documentation/`` (for our PythonFMU FMUs this
        halves the bytes written per instance).  Nothing is written outside ``dest``; the bytes
        written are counted against ``max_extracted_bytes``.  On any failure the folder is removed and
        :class:`FmuError` raised.
        """
        folder = Path(tempfile.mkdtemp(prefix="iqv_fmu_")) if dest is None else Path(dest)
        root = os.path.realpath(folder)
        budget = self.limits.max_extracted_bytes
        current = ""
        made: set[str] = {root}
        try:
            with zipfile.ZipFile(self.path) as z:
                for info in self.members:
                    if platform_dir is not None and not _needed(info.filename, platform_dir):
                        continue
                    current = info.filename
                    # the names were checked (no absolute path, no "..", no backslash): a plain join stays
                    # inside; normpath is a guard that needs no file system call
                    target = os.path.normpath(os.path.join(root, info.filename))
                    if not target.startswith(root + os.sep):
                        raise FmuError(f"{self.path}: member {info.filename!r} leaves the extraction folder")
                    if info.is_dir():
                        os.makedirs(target, exist_ok=True)
                        made.add(target)
                        continue
                    parent = os.path.dirname(target)
                    if parent not in made:
                        os.makedirs(parent, exist_ok=True)
                        made.add(parent)
                    with z.open(info) as src, open(target, "xb") as out:
                        while chunk := src.read(_CHUNK):
                            budget -= len(chunk)
                            if budget < 0:
                                raise FmuError(f"{self.path}: extraction passed the limit of "
                                               f"{_mib(self.limits.max_extracted_bytes)} "
                                               f"(set {_ENV['max_extracted_bytes']} to allow more)")
                            out.write(chunk)
        except FmuError:
            shutil.rmtree(folder, ignore_errors=True)
            raise
        except (zipfile.BadZipFile, OSError, EOFError, zlib.error, NotImplementedError, RuntimeError) as exc:
            shutil.rmtree(folder, ignore_errors=True)
            raise FmuError(f"{self.path}: corrupt member {current!r}: {_first_line(exc)}") from None
        except BaseException:
            shutil.rmtree(folder, ignore_errors=True)
            raise
        return folder


def _same_member(a: zipfile.ZipInfo, b: zipfile.ZipInfo) -> bool:
    """Two entries of one name that extract to the same thing: two folder entries, or one file's bytes twice."""
    if a.is_dir() or b.is_dir():
        return a.is_dir() and b.is_dir() and a.file_size == b.file_size == 0
    return a.file_size == b.file_size and a.CRC == b.CRC


def _needed(name: str, platform_dir: str) -> bool:
    """Whether running on ``platform_dir`` needs the member ``name`` (see :meth:`FmuArchive.extract`)."""
    top, _, rest = name.partition("/")
    if top == "binaries":
        return rest.partition("/")[0] in ("", platform_dir)
    return top not in ("sources", "documentation")


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _parser() -> etree.XMLParser:
    # Every protection spelled out instead of trusting the library's defaults.
    return etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, dtd_validation=False,
                           attribute_defaults=False, huge_tree=False, remove_pis=True, remove_comments=True)


def parse_untrusted_xml(path: Path | str, data: bytes, what: str, max_variables: int | None = None) -> Any:
    """Parse XML from somebody else (``what`` names it in messages); returns the root element.

    Entity expansion off, no network, no DTD loading, no processing instructions, no huge trees; a
    document that declares a DTD at all is refused with one :class:`FmuError` line.  ``max_variables``:
    refuse a document with more children of ``<ModelVariables>`` (counted as it is parsed; the parse stops
    at the first one beyond).
    """
    refused = FmuError(f"{path}: {what} declares a DTD (<!DOCTYPE ...>); DTDs and entities are not allowed, "
                       "refused")
    try:
        if max_variables is None:
            root = etree.fromstring(data, parser=_parser())
        else:
            root = _parse_counting(path, data, what, max_variables)
    except etree.XMLSyntaxError as exc:
        if b"<!DOCTYPE" in data:  # e.g. an attribute that names an external entity: lxml stops there
            raise refused from None
        raise FmuError(f"{path}: unreadable {what} ({_first_line(exc)})") from None
    info = root.getroottree().docinfo
    if info.doctype or info.internalDTD is not None or info.externalDTD is not None:
        raise refused
    return root


def _parse_counting(path: Path | str, data: bytes, what: str, max_variables: int) -> Any:
    """:func:`parse_untrusted_xml`'s parse, counting the children of ``<ModelVariables>`` as they start."""
    import io

    events = etree.iterparse(io.BytesIO(data), events=("start", "end"), resolve_entities=False, no_network=True,
                             load_dtd=False, dtd_validation=False, attribute_defaults=False, huge_tree=False,
                             remove_pis=True, remove_comments=True)
    depth, inside, count = 0, -1, 0
    for event, el in events:
        if event == "end":
            depth -= 1
            if depth == inside:
                inside = -1
            continue
        depth += 1
        if inside >= 0 and depth == inside + 2:
            count += 1
            if count > max_variables:
                raise FmuError(f"{path}: {what} declares more than {max_variables:,} variables, the limit (set "
                               f"{_ENV['max_variables']} or --max-variables to allow more)")
        elif inside < 0 and el.tag == "ModelVariables":
            inside = depth - 1
    return events.root


def parse_description(path: Path | str, data: bytes, limits: ArchiveLimits | None = None) -> Any:
    """Parse ``modelDescription.xml`` safely (:func:`parse_untrusted_xml`), its variables counted against
    ``limits.max_variables`` (default :data:`DEFAULT_LIMITS`); returns the root element."""
    limits = limits if limits is not None else DEFAULT_LIMITS
    return parse_untrusted_xml(path, data, "modelDescription.xml", limits.max_variables)
