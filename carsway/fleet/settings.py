"""What a fleet run analyses with, and the hashes that make a re-run skip finished logs.

A log is "already analysed" when its content hash (SHA-256 of its bytes) and
the settings hash both match the manifest entry.  The settings hash covers
everything that can change a number in the dataset: the
:class:`~carsway.analysis.AnalysisConfig`, the reader options, the forced
format, the carsway version and the fleet schema version.
"""

from __future__ import annotations

import hashlib
import json
import mmap
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

from carsway import __version__
from carsway.analysis import AnalysisConfig
from carsway.errors import IngestError
from carsway.ingest import ReadOptions

#: Version of the dataset layout and of the per-log work unit; bump it when
#: either changes what ends up in the dataset (re-runs then re-analyse).
FLEET_SCHEMA = "carsway.fleet/1"

#: Bytes read per step when hashing a log (bounded memory for any file size).
HASH_CHUNK_BYTES = 1 << 20


@dataclass(frozen=True)
class FleetSettings:
    """The settings every log of a fleet run is analysed with.

    Parameters
    ----------
    config : AnalysisConfig
        Analysis settings (the same as ``carsway analyze``).
    options : ReadOptions
        Reader options (channel map, units, metadata overrides ...).
    fmt : str or None
        Forced reader name; ``None`` detects each log's format by content.
    """

    config: AnalysisConfig = field(default_factory=AnalysisConfig)
    options: ReadOptions = field(default_factory=ReadOptions)
    fmt: str | None = None

    def to_dict(self) -> dict:
        """Plain, JSON-able form (also what the settings hash is taken of)."""
        analysis = self.config.to_dict()
        analysis["extra"] = dict(self.config.extra)
        opts = asdict(self.options)
        opts["channel_map"] = dict(self.options.channel_map) if self.options.channel_map else None
        opts["metadata"] = dict(self.options.metadata or {})
        return {
            "fleet_schema": FLEET_SCHEMA,
            "carsway_version": __version__,
            "format": self.fmt,
            "analysis": analysis,
            "read_options": opts,
        }

    @property
    def hash(self) -> str:
        """``sha256:<hex>`` of the canonical JSON of :meth:`to_dict`."""
        text = json.dumps(self.to_dict(), sort_keys=True, default=str, separators=(",", ":"))
        return "sha256:" + hashlib.sha256(text.encode("utf-8")).hexdigest()


def log_key(path: Path | str) -> str:
    """Stable identifier of a log: 16 hex digits of SHA-256 of its resolved path."""
    return hashlib.sha256(str(Path(path).resolve()).encode("utf-8")).hexdigest()[:16]


def _files_of(path: Path) -> list[Path]:
    """The files of a log: the file itself, or every non-hidden file of a log folder, sorted."""
    if not path.is_dir():
        return [path]
    out = []
    for p in sorted(path.rglob("*")):
        rel = p.relative_to(path)
        if p.is_file() and not any(part.startswith(".") for part in rel.parts):
            out.append(p)
    return out


def file_stamp(path: Path | str) -> str:
    """Cheap change detector: size and modification time (ns) of the log's files.

    Used by workers to notice a log that changed between hashing and analysis;
    never used to decide a skip (that is the content hash's job).
    """
    path = Path(path)
    parts = []
    try:
        for f in _files_of(path):
            st = f.stat()
            parts.append(f"{f.relative_to(path) if path.is_dir() else f.name}:{st.st_size}:{st.st_mtime_ns}")
    except OSError as exc:
        raise IngestError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    return ";".join(parts)


def content_hash(path: Path | str) -> str:
    """``sha256:<hex>`` of a log's bytes.

    A log folder (e.g. a Sensor Logger export) hashes the relative name,
    size and bytes of each of its non-hidden files in sorted order.  A
    regular file is hashed through a memory map: one call that holds no GIL
    while it runs (the fleet hashes on a second thread during the
    analysis), and no copy of the bytes; other files (pipes, empty files)
    are read in 1 MiB chunks.

    Raises
    ------
    IngestError
        If the log cannot be read.
    """
    path = Path(path)
    h = hashlib.sha256()
    try:
        files = _files_of(path)
        for f in files:
            if path.is_dir():
                h.update(str(f.relative_to(path)).encode("utf-8") + b"\0")
                h.update(str(f.stat().st_size).encode("ascii") + b"\0")
            with open(f, "rb", buffering=0) as fh:
                _hash_file(h, fh)
    except OSError as exc:
        raise IngestError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    return "sha256:" + h.hexdigest()


def _hash_file(h, fh) -> None:
    """Feed the bytes of the open binary file ``fh`` to the hash ``h``."""
    try:
        size = os.fstat(fh.fileno()).st_size
        mapped = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) if size > 0 else None
    except (OSError, ValueError):  # not mappable (a pipe, a special file): read it
        mapped = None
    if mapped is not None:
        with mapped:
            h.update(mapped)
        return
    buf = bytearray(HASH_CHUNK_BYTES)
    view = memoryview(buf)
    while True:
        n = fh.readinto(buf)
        if not n:
            break
        h.update(view[:n])


def default_jobs() -> int:
    """Worker processes used when ``--jobs`` is not given: the CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)
