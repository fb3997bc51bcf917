"""The fleet dataset on disk: hive-partitioned windows, a manifest, atomic writes.

Layout of a dataset folder ``OUT``::

    OUT/.carsway-output          marker: carsway owns this folder
    OUT/fleet.json               schema, settings, counts of the last run
    OUT/manifest.json            one entry per log (done or failed), compacted
    OUT/journal.jsonl            entries appended since the last compaction
    OUT/logs.parquet             the manifest as a table (one row per log)
    OUT/windows/vehicle=<v>/date=<YYYY-MM-DD>/part-<log id>.parquet
    OUT/summary/...              fleet summaries (see carsway.fleet.summary)

``OUT/windows`` is the dataset: ``pandas.read_parquet("OUT/windows")``,
``pyarrow.dataset.dataset("OUT/windows", partitioning="hive")``,
``dask.dataframe.read_parquet("OUT/windows")`` and DuckDB's
``read_parquet('OUT/windows/*/*/*.parquet', hive_partitioning=true)`` read it
directly.  Partition values are URI-encoded (``/`` in a vehicle name becomes
``%2F``), as pyarrow's hive partitioning expects.

Consistency rules (a killed run leaves a usable dataset):

* a partition file is written to a hidden temporary name and renamed into
  place, so it is either complete or absent (a file damaged by a power
  failure is detected by its footer and its log analysed again);
* a log's file is named after the log (``part-<log id>``): re-analysing a
  changed log replaces its file in one rename;
* the manifest is the truth: an entry is appended to the journal only after
  its file is in place, and a superseded file is deleted only after that;
  files no entry refers to (left by a kill at the wrong moment) and stale
  temporary files are removed at the start of the next run;
* one run at a time: a lock file (``flock``) refuses a second writer.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from urllib.parse import quote

from carsway.errors import OutputError
from carsway.outputs import prepare_output_dir, write_json_atomic, write_parquet_atomic

#: Partition value of a log without a vehicle name or without absolute time.
UNKNOWN = "unknown"


def partition_value(value) -> str:
    """URI-encode a partition value (pyarrow's hive ``segment_encoding="uri"``)."""
    text = str(value).strip() if value is not None else ""
    return quote(text or UNKNOWN, safe="")


class FleetDataset:
    """A fleet dataset folder (see the module docstring).

    Parameters
    ----------
    root : path
    create : bool
        Create the folder (with carsway's marker) if needed; otherwise it must
        be an existing fleet dataset.
    force : bool
        Allow writing into an existing folder carsway did not create.
    inputs : iterable of path
        The run's inputs (the dataset must not be one of them).
    """

    def __init__(self, root: Path | str, create: bool = False, force: bool = False, inputs=()):
        self.root = Path(root)
        if create:
            prepare_output_dir(self.root, force=force, inputs=inputs)
            self.windows_dir.mkdir(exist_ok=True)
        elif not (self.root / "manifest.json").exists() and not self.journal_path.exists():
            raise OutputError(f"{self.root}: not a carsway fleet dataset (no manifest.json); "
                              "create one with `carsway fleet analyze LOGS --out DATASET`")
        self._lock_fh = None
        self._journal_fh = None
        self.entries: dict[str, dict] = self._load_entries()

    # --- paths ---------------------------------------------------------------------------------
    @property
    def windows_dir(self) -> Path:
        return self.root / "windows"

    @property
    def journal_path(self) -> Path:
        return self.root / "journal.jsonl"

    @property
    def manifest_path(self) -> Path:
        return self.root / "manifest.json"

    def partition_path(self, key: str, vehicle, date) -> str:
        """Relative path (from ``root``) of the file of log ``key``."""
        return (f"windows/vehicle={partition_value(vehicle)}/date={partition_value(date)}/"
                f"part-{key}.parquet")

    # --- locking ------------------------------------------------------------------------------------
    def lock(self) -> "FleetDataset":
        """Take the writer lock (released by :meth:`close` or when the process dies)."""
        fh = open(self.root / ".lock", "a+")
        try:
            import fcntl

            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except ImportError:  # no flock (Windows): one writer is the user's responsibility
            pass
        except OSError:
            fh.seek(0)
            who = fh.read().strip() or "another process"
            fh.close()
            raise OutputError(f"{self.root}: another carsway fleet run ({who}) is writing to this dataset; "
                              "wait for it to finish or use another --out") from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()}\n")
        fh.flush()
        self._lock_fh = fh
        return self

    def close(self) -> None:
        """Close the journal and release the lock (call :meth:`compact` first)."""
        if self._journal_fh is not None:
            self._journal_fh.close()
            self._journal_fh = None
        if self._lock_fh is not None:
            self._lock_fh.close()
            self._lock_fh = None

    # --- manifest -------------------------------------------------------------------------------------
    def _load_entries(self) -> dict[str, dict]:
        entries: dict[str, dict] = {}
        if self.manifest_path.exists():
            try:
                doc = json.loads(self.manifest_path.read_text(encoding="utf-8"))
            except json.JSONDecodeError as exc:
                raise OutputError(f"{self.manifest_path} line {exc.lineno}: not valid JSON ({exc.msg}); "
                                  "the dataset's manifest is damaged") from None
            for e in doc.get("logs", []):
                entries[e["key"]] = e
        if self.journal_path.exists():
            lines = self.journal_path.read_text(encoding="utf-8").splitlines()
            for i, line in enumerate(lines):
                if not line.strip():
                    continue
                try:
                    e = json.loads(line)
                except json.JSONDecodeError:
                    if i == len(lines) - 1:
                        continue  # the last line of a killed run may be cut short
                    raise OutputError(f"{self.journal_path} line {i + 1}: not valid JSON; "
                                      "the dataset's journal is damaged") from None
                entries[e["key"]] = e
        return entries

    def record(self, entry: dict) -> None:
        """Append ``entry`` to the journal (flushed: it survives a killed process)."""
        if self._journal_fh is None:
            self._journal_fh = open(self.journal_path, "a", encoding="utf-8")
        from carsway.outputs import _jsonable

        self._journal_fh.write(json.dumps(_jsonable(entry), allow_nan=False, separators=(",", ":")) + "\n")
        self._journal_fh.flush()
        self.entries[entry["key"]] = entry

    def compact(self) -> None:
        """Write ``manifest.json`` and ``logs.parquet`` from all entries, then empty the journal."""
        logs = [self.entries[k] for k in sorted(self.entries)]
        write_json_atomic(self.manifest_path, {"schema": "carsway.fleet.manifest/1", "logs": logs})
        if self._journal_fh is not None:
            self._journal_fh.close()
            self._journal_fh = None
        if self.journal_path.exists():
            os.replace(self._empty_journal(), self.journal_path)
        from carsway.fleet.tables import logs_table

        write_parquet_atomic(self.root / "logs.parquet", logs_table(logs))

    def _empty_journal(self) -> Path:
        tmp = self.root / ".journal.jsonl.empty"
        tmp.write_text("", encoding="utf-8")
        return tmp

    # --- partition files ----------------------------------------------------------------------------
    def write_partition(self, rel: str, table) -> None:
        """Write one log's windows: complete or not at all (temporary file, then rename).

        No ``fsync`` per file (0.6 of its 2 ms on the benchmark's 50 kB files): a
        killed process cannot leave a partial file, and after a power failure a
        file whose bytes never reached the disk fails :meth:`partition_ok` and
        its log is analysed again.  String columns are dictionary-encoded (one
        value per file).
        """
        import pyarrow.parquet as pq

        from carsway.outputs import write_atomic

        path = self.root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, lambda fh: pq.write_table(table, fh, use_dictionary=["log_id", "source"]), fsync=False)

    def partition_ok(self, entry: dict) -> bool:
        """True if a done entry's file exists and its footer says it holds the entry's records."""
        import pyarrow.parquet as pq

        rel = entry.get("partition")
        if not rel:
            return False
        try:
            return pq.read_metadata(self.root / rel).num_rows == entry.get("n_windows")
        except (OSError, ValueError):  # missing, truncated or not Parquet (ArrowInvalid): analyse again
            return False

    def remove_file(self, rel: str | None) -> None:
        if not rel:
            return
        path = self.root / rel
        try:
            path.unlink()
        except FileNotFoundError:
            return
        self._prune_dirs(path.parent)

    def _prune_dirs(self, d: Path) -> None:
        while d != self.windows_dir and self.windows_dir in d.parents:
            try:
                d.rmdir()
            except OSError:
                return
            d = d.parent

    def done_files(self) -> list[Path]:
        """The partition files of every done log (what the dataset holds)."""
        return [self.root / e["partition"] for k, e in sorted(self.entries.items())
                if e.get("status") == "done" and e.get("partition")]

    def sweep(self) -> dict[str, int]:
        """Remove stale temporary files and files no manifest entry refers to."""
        referenced = {p.resolve() for p in self.done_files()}
        removed = {"temporary": 0, "orphaned": 0}
        if not self.windows_dir.exists():
            return removed
        for p in list(self.windows_dir.rglob("*")):
            if not p.is_file():
                continue
            if p.name.startswith(".") and p.name.endswith(".part"):
                p.unlink(missing_ok=True)
                removed["temporary"] += 1
            elif p.suffix == ".parquet" and p.resolve() not in referenced:
                p.unlink(missing_ok=True)
                self._prune_dirs(p.parent)
                removed["orphaned"] += 1
        return removed

    def write_description(self, doc: dict) -> None:
        write_json_atomic(self.root / "fleet.json", doc)

    def description(self) -> dict:
        try:
            return json.loads((self.root / "fleet.json").read_text(encoding="utf-8"))
        except (FileNotFoundError, json.JSONDecodeError):
            return {}
