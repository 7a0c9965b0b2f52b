"""FMUs that travel with a campaign: workers that do not share the client's file system.

A case names its FMUs as the client sees them (``cranger.fmu``, ``native/bsiqv.fmu``, ``/data/vessel.fmu``),
with ``--map`` a mapping file and with ``--vehicle my.json`` a vehicle data file.  On a cluster that is not our
own LocalCluster those names mean nothing on the workers (another machine, another container, a stale copy
of the same name).  So:

* **client** (:func:`collect`): every distinct FMU, mapping and vehicle file of the cases is resolved as the
  client resolves it, read once and hashed (SHA-256);
* **shipping** (:class:`FmuShipment`, a Dask worker plugin): the bytes go to the scheduler once and from it to
  every worker once, also to a worker that joins later or is restarted; the worker checks the hash of what
  arrived, stores it as ``<worker.local_directory>/iqv-fmus/<sha256>/<name>`` (written under a temporary name
  and renamed, then read back and hashed again; a file already there with the right hash is kept), and
  frees the bytes;
* **cases** (:func:`run_shipped`): each task carries ``name -> (sha256, file name)`` for its cases; the worker
  runs each case on its stored copies (its scenario's file names replaced by their paths), so a result
  never depends on a worker's own file of the same name; a case whose file could not be stored there (a
  full disk) is a failed row with reason :data:`TRANSFER_FAILED` and the error, never a traceback;
* **the end**: the client removes the plugin from the scheduler (:meth:`Shipment.withdraw`), and each worker
  deletes the copies that no other campaign on it still uses.

The bytes live in the scheduler's memory for the length of the campaign (one copy; ~0.6-0.8 MB per
PythonFMU FMU, ~40 kB per native one).  Our FMUs are self-contained archives: a PythonFMU FMU carries its
Python sources and PythonFMU's runtime in ``resources/`` (it runs in the worker's interpreter, which needs
numpy and this package's requirements), a native one its C binary; so the ``.fmu`` file is all that travels.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import os
import shutil
import threading
import time
import uuid
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

from ..cosim.plan import resolve_fmu
from ..errors import IqvError
from ..model.roles import ROLES
from .cases import CampaignCase
from .factors import CampaignError

#: the folder in a worker's local directory that holds the shipped files, one subfolder per SHA-256
CACHE_FOLDER = "iqv-fmus"
#: the reason of a case whose FMU (or mapping file) is not on the worker that ran it
TRANSFER_FAILED = "fmu-transfer"
#: the scenario fields that name a file that travels (``vehicle`` only when it is a data file, ``*.json``)
SHIPPED_FIELDS = (*ROLES, "mapping", "vehicle")
#: how a campaign sends its files: ``auto`` (unless the client's cluster is a LocalCluster), always, never
SHIP_MODES = ("auto", "always", "never")
#: the most bytes a campaign sends with it (the scheduler holds them in memory while it runs)
MAX_SHIPMENT_BYTES = 1 << 30

#: where a file travels: (sha256, file name), or (None, why the client could not send it)
Where = tuple[str | None, str]


class TransferError(IqvError):
    """A case's file is not on this worker (it could not be stored, or the client could not send it)."""


def shipped_text(case: CampaignCase, field: str) -> str | None:
    """The file the case's ``field`` names, if that is a file that travels (a vehicle's name is not: it is one of
    this package's data files, on every worker)."""
    text = case.scenario.get(field)
    if not text or not isinstance(text, str) or (field == "vehicle" and not text.endswith(".json")):
        return None
    return text


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@dataclasses.dataclass
class Shipment:
    """The files a campaign sends to its workers (see the module docstring)."""

    where: dict[str, Where]                       #: a case's file text -> (sha256, file name) or (None, why)
    payload: dict[str, tuple[tuple[str, ...], bytes]]  #: sha256 -> (file names, bytes); emptied once sent
    read_s: float = 0.0                           #: reading and hashing them on the client [s]
    name: str = ""                                #: the plugin's name on the scheduler, once sent
    sent_s: float = 0.0                           #: registering the plugin: to the scheduler, every worker stored [s]
    workers: int = 0                              #: workers that had it when it was sent
    failed: dict[str, dict[str, str]] = dataclasses.field(default_factory=dict)  #: worker -> file -> why not stored
    sizes: dict[str, tuple[tuple[str, ...], int]] = dataclasses.field(default_factory=dict)  #: sha256 -> (names, bytes)

    def __post_init__(self) -> None:
        self.sizes = {sha: (names, len(data)) for sha, (names, data) in self.payload.items()}

    @property
    def nbytes(self) -> int:
        """Bytes sent to each worker."""
        return sum(size for _, size in self.sizes.values())

    def files_of(self, cases: Iterable[CampaignCase]) -> dict[str, Where]:
        """The part of :attr:`where` that ``cases`` use (what a task carries)."""
        out: dict[str, Where] = {}
        for case in cases:
            for field in SHIPPED_FIELDS:
                text = shipped_text(case, field)
                if text and text in self.where:
                    out[text] = self.where[text]
        return out

    def send(self, client: Any) -> None:
        """Register the plugin: the scheduler keeps the bytes and every worker, now and later, stores them.

        Raises
        ------
        CampaignError
            One line when the scheduler or a worker cannot take the plugin (nothing has run yet).
        """
        name = f"iqv-fmus-{uuid.uuid4().hex[:12]}"
        self.workers = len(client.scheduler_info(n_workers=-1)["workers"])
        t0 = time.perf_counter()
        try:
            client.register_plugin(FmuShipment(self.payload, name), name=name)
        except Exception as exc:  # noqa: BLE001  (a connection lost, a worker that cannot unpickle it, ...)
            self.name = name      # withdraw() removes it from the scheduler if it got there
            what = " ".join(str(exc).split())[:300] or type(exc).__name__
            raise CampaignError(f"cannot send the campaign's FMU files to the workers: {type(exc).__name__}: "
                                f"{what} (or let the workers read them from a shared file system: --ship-fmus "
                                "never)") from None
        self.name = name
        self.sent_s = time.perf_counter() - t0
        self.payload = {}  # the scheduler holds them now
        try:
            found = client.run(failures, list(self.sizes))
        except Exception:  # noqa: BLE001  (a worker gone since: its cases say it if it matters)
            found = {}
        names = {sha: names[0] for sha, (names, _) in self.sizes.items()}
        self.failed = {worker: {names[sha]: why for sha, why in errors.items()}
                       for worker, errors in found.items() if errors}

    def withdraw(self, client: Any) -> None:
        """Remove the plugin from the scheduler (each worker deletes the copies no other campaign uses)."""
        if self.name:
            with contextlib.suppress(Exception):  # a cluster that went away: nothing to remove
                client.unregister_worker_plugin(self.name)

    def doc(self) -> dict[str, Any]:
        """What the manifest records about the shipping (``campaign.json``, ``cluster.fmus_sent``)."""
        return {"files": {text: {"sha256": sha, "name": name} if sha else {"error": name}
                          for text, (sha, name) in sorted(self.where.items())},
                "distinct_files": len(self.sizes), "bytes_per_worker": self.nbytes,
                "workers_at_start": self.workers, "read_and_hash_s": round(self.read_s, 4),
                "send_s": round(self.sent_s, 4), "not_stored": self.failed}

    def summary(self) -> list[str]:
        """Progress lines: what was sent, and each worker that could not store a file."""
        lines = [f"sent {len(self.sizes)} file(s) (FMUs, mapping, vehicle), {self.nbytes / 1e6:.2f} MB, to "
                 f"{self.workers} worker(s) in {self.sent_s:.2f} s (checked by SHA-256, stored in each worker's "
                 "local directory)"]
        for worker, errors in sorted(self.failed.items()):
            for name, why in sorted(errors.items()):
                lines.append(f"worker {worker} could not store {name} ({why}); its cases that need it fail with "
                             f"reason {TRANSFER_FAILED}")
        return lines


def _source(field: str, text: str) -> Path:
    """The file the client means by ``text`` (an FMU as the plan resolves it, a mapping or a vehicle data file)."""
    if field in ("mapping", "vehicle"):
        return Path(text)
    return resolve_fmu(text, build_missing=False)


def collect(cases: Sequence[CampaignCase]) -> Shipment:
    """Read and hash every distinct file the cases name; a file the client cannot resolve or read is not sent
    (its cases fail on the workers with reason :data:`TRANSFER_FAILED` and the client's error).

    Raises
    ------
    CampaignError
        When the files together exceed what the scheduler can hold (:data:`MAX_SHIPMENT_BYTES`).
    """
    t0 = time.perf_counter()
    where: dict[str, Where] = {}
    payload: dict[str, tuple[tuple[str, ...], bytes]] = {}
    for case in cases:
        for field in SHIPPED_FIELDS:
            text = shipped_text(case, field)
            if not text or text in where:
                continue
            try:
                path = _source(field, text)
                data = path.read_bytes()
            except (IqvError, OSError) as exc:
                why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
                where[text] = (None, f"the client could not send {text}: {why}")
                continue
            sha = _sha256(data)
            names, _ = payload.get(sha, ((), data))
            if path.name not in names:
                names = (*names, path.name)
            payload[sha] = (names, data)
            where[text] = (sha, path.name)
    shipment = Shipment(where, payload, time.perf_counter() - t0)
    if shipment.nbytes > MAX_SHIPMENT_BYTES:
        raise CampaignError(f"the campaign's FMU files total {shipment.nbytes / 2**20:.0f} MiB, more than the "
                            f"{MAX_SHIPMENT_BYTES // 2**20} MiB sent to the workers with it; put them on a file "
                            "system the workers share and use --ship-fmus never")
    return shipment


# ---- the worker side ----------------------------------------------------------------------------------------

_LOCK = threading.Lock()
_STORED: dict[str, Path] = {}     #: sha256 -> its folder on this worker
_FAILED: dict[str, str] = {}      #: sha256 -> why it could not be stored here
_USERS: dict[str, set[str]] = {}  #: sha256 -> the shipments (plugin names) on this worker that hold it


def store(root: Path, sha: str, names: Sequence[str], data: bytes) -> Path:
    """Store ``data`` as ``root/<sha>/<name>`` for each name; the folder.

    Raises
    ------
    TransferError
        The bytes that arrived, or the stored file read back, do not have the hash ``sha``, or a name is not
        a plain file name.
    OSError
        A file cannot be written (a full disk, permissions).
    """
    if _sha256(data) != sha:
        raise TransferError(f"the bytes that arrived do not have the SHA-256 {sha[:12]}")
    folder = root / sha
    folder.mkdir(parents=True, exist_ok=True)
    for name in names:
        if Path(name).name != name or name in ("", ".", ".."):
            raise TransferError(f"{name!r} is not a file name")
        target = folder / name
        if target.is_file() and _file_sha256(target) == sha:
            continue
        part = folder / f".{name}.{os.getpid()}.{threading.get_ident()}.part"
        try:
            with open(part, "wb") as f:
                f.write(data)
            os.replace(part, target)
        finally:
            with contextlib.suppress(OSError):
                part.unlink()
        if _file_sha256(target) != sha:
            raise TransferError(f"the copy stored as {target} does not have the SHA-256 {sha[:12]}")
    return folder


class FmuShipment(WorkerPlugin):
    """Dask worker plugin: store a campaign's files in the worker's local directory (see the module docstring).

    A file that cannot be stored is remembered with its error, not raised: the cases that need it become
    failed rows with reason :data:`TRANSFER_FAILED` (a raise would fail the whole registration, for every
    worker, with a traceback).
    """

    idempotent = False

    def __init__(self, payload: Mapping[str, tuple[tuple[str, ...], bytes]], name: str) -> None:
        self.payload = dict(payload)
        self.name = name
        self.shas = tuple(payload)

    def setup(self, worker: Any) -> None:
        root = Path(worker.local_directory) / CACHE_FOLDER
        with _LOCK:
            for sha, (names, data) in self.payload.items():
                _USERS.setdefault(sha, set()).add(self.name)
                try:
                    _STORED[sha] = store(root, sha, names, data)
                    _FAILED.pop(sha, None)
                except (OSError, TransferError) as exc:
                    _STORED.pop(sha, None)
                    _FAILED[sha] = f"{type(exc).__name__}: {' '.join(str(exc).split())[:300]}"
                    shutil.rmtree(root / sha, ignore_errors=True)  # no part-written copy takes up the disk
        self.payload = {}  # the worker keeps the plugin object: not the bytes

    def teardown(self, worker: Any) -> None:
        with _LOCK:
            for sha in self.shas:
                users = _USERS.get(sha, set())
                users.discard(self.name)
                if not users:
                    _USERS.pop(sha, None)
                    _FAILED.pop(sha, None)
                    folder = _STORED.pop(sha, None)
                    if folder is not None:
                        shutil.rmtree(folder, ignore_errors=True)


def failures(shas: Iterable[str]) -> dict[str, str]:
    """sha256 -> why it could not be stored on this worker, for those of ``shas`` that could not (a
    ``client.run`` probe after :meth:`Shipment.send`)."""
    with _LOCK:
        return {sha: _FAILED[sha] for sha in shas if sha in _FAILED}


def local_copy(where: Where) -> Path:
    """This worker's stored copy of a shipped file; :class:`TransferError` (one line) if it has none."""
    sha, name = where
    if sha is None:
        raise TransferError(name)
    with _LOCK:
        folder, failed = _STORED.get(sha), _FAILED.get(sha)
    if folder is None:
        why = f"it could not be stored there: {failed}" if failed else "it never arrived"
        raise TransferError(f"{name} (SHA-256 {sha[:12]}) is not on this worker: {why}")
    path = folder / name
    if not path.is_file():
        raise TransferError(f"{name} (SHA-256 {sha[:12]}): its copy on this worker, {path}, is gone")
    return path


def localise(case: CampaignCase, files: Mapping[str, Where]) -> CampaignCase:
    """The case with each shipped file name replaced by this worker's copy (key, label and factors kept)."""
    scenario = dict(case.scenario)
    for field in SHIPPED_FIELDS:
        text = shipped_text(case, field)
        if text and text in files:
            scenario[field] = str(local_copy(files[text]))
    return dataclasses.replace(case, scenario=scenario)


def _transfer_row(case: CampaignCase, exc: TransferError) -> dict[str, Any]:
    from .worker import base_row

    row = base_row(case)
    row.update(status="failed", reason=TRANSFER_FAILED, error=str(exc), wall_s=0.0)
    return row


def run_shipped(fn: Callable[[list[CampaignCase], str | None], list[dict[str, Any]]], cases: list[CampaignCase],
                out_root: str | None, files: Mapping[str, Where]) -> list[dict[str, Any]]:
    """Run ``fn`` (an engine's task function) on the cases with their files replaced by this worker's copies.

    The rows are in the order of ``cases``; a case whose file is not here is a failed row with reason
    :data:`TRANSFER_FAILED`.  Each row's ``plant`` and ``controller`` columns name the client's files (the
    copies keep their names).
    """
    runnable: list[CampaignCase] = []
    rows: dict[str, dict[str, Any]] = {}
    for case in cases:
        try:
            runnable.append(localise(case, files))
        except TransferError as exc:
            rows[case.key] = _transfer_row(case, exc)
    if runnable:
        for row in fn(runnable, out_root):
            rows[row["key"]] = row
    return [rows[case.key] for case in cases]


def check_ship_mode(mode: Any) -> str:
    """``mode`` if it is one of :data:`SHIP_MODES`, else one line."""
    if mode not in SHIP_MODES:
        raise CampaignError(f"--ship-fmus {mode!r}: choose one of {', '.join(SHIP_MODES)}")
    return str(mode)


def ships(client: Any, mode: str) -> bool:
    """Whether a campaign on ``client`` sends its files (``auto``: unless the client's cluster is a
    :class:`distributed.LocalCluster`, whose workers are processes of this machine)."""
    if check_ship_mode(mode) != "auto":
        return mode == "always"
    from distributed import LocalCluster

    return not isinstance(getattr(client, "cluster", None), LocalCluster)
