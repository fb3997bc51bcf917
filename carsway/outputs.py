"""Safe output writing: atomic files and output folders carsway owns.

Rules (the brief's "nothing the user gave is lost or overwritten"):

* every file is written to a temporary name in the same folder and renamed
  into place, so a killed run never leaves a half-written file;
* an output folder is created with a marker file ``.carsway-output``;
  carsway writes into an existing folder only if it carries that marker (it
  created it) or the user passed ``force=True``;
* an output path that is one of the inputs is refused.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Iterable

from carsway.errors import OutputError

MARKER = ".carsway-output"


def prepare_output_dir(path: Path | str, force: bool = False, inputs: Iterable[Path | str] = ()) -> Path:
    """Create ``path`` (with its marker) or check that carsway may write into it.

    Raises
    ------
    OutputError
        If ``path`` is an existing file, an input, or an existing non-empty
        folder carsway did not create and ``force`` is false.
    """
    path = Path(path)
    resolved_inputs = {Path(p).resolve() for p in inputs}
    if path.resolve() in resolved_inputs:
        raise OutputError(f"{path}: the output folder is one of the inputs; choose another --out")
    if path.exists() and not path.is_dir():
        raise OutputError(f"{path}: exists and is not a folder; choose another --out")
    if path.is_dir():
        has_marker = (path / MARKER).exists()
        if not has_marker and any(path.iterdir()) and not force:
            raise OutputError(
                f"{path}: folder exists and was not created by carsway; "
                "choose another --out or pass --force to write into it"
            )
    else:
        try:
            path.mkdir(parents=True)
        except OSError as exc:
            raise OutputError(f"{path}: cannot create output folder ({exc.strerror or exc})") from None
    marker = path / MARKER
    if not marker.exists():
        marker.write_text("This folder was created by carsway; carsway may overwrite its files.\n")
    return path


def check_not_input(path: Path | str, inputs: Iterable[Path | str]) -> None:
    """Refuse to write ``path`` if it is one of ``inputs``."""
    p = Path(path).resolve()
    for q in inputs:
        if Path(q).resolve() == p:
            raise OutputError(f"{path}: refusing to overwrite an input file")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_atomic(path: Path | str, write, fsync: bool = True) -> Path:
    """Write ``path`` atomically: ``write(fh)`` fills a hidden temporary file beside it (flushed, fsynced
    unless ``fsync=False``, with the permissions a plain ``open()`` would give), which is then renamed into
    place; on any error the temporary file is removed and ``path`` is untouched.

    Without the fsync the write is still atomic against a killed process (the rename happens only after
    the last byte was handed to the kernel), not against a power failure; callers that pass
    ``fsync=False`` must detect a file that never reached the disk (see
    :meth:`carsway.fleet.FleetDataset.partition_ok`)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        # mkstemp creates 0600; give the file the permissions a plain open() would
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            if fsync:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def write_bytes_atomic(path: Path | str, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically."""
    return write_atomic(Path(path), lambda fh: fh.write(data))


def write_text_atomic(path: Path | str, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: Path | str, obj) -> Path:
    """Write ``obj`` as indented JSON atomically (NaN written as null)."""
    return write_text_atomic(path, json.dumps(_jsonable(obj), indent=2, allow_nan=False) + "\n")


def write_parquet_atomic(path: Path | str, table) -> Path:
    """Write a pandas DataFrame or pyarrow Table to ``path`` atomically.

    Floating-point columns are written without dictionary encoding: measured signals rarely
    repeat a value, so pyarrow builds a dictionary, finds it too large and falls back, which cost
    100 of the 117 ms of a one-hour ``series.parquet`` (180,000 x 8) and made the file 19 % larger.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    if not isinstance(table, pa.Table):
        table = pa.Table.from_pandas(table, preserve_index=False)
    dictionary = [f.name for f in table.schema if not pa.types.is_floating(f.type)]
    return write_atomic(Path(path), lambda fh: pq.write_table(table, fh, use_dictionary=dictionary))


def _jsonable(obj):
    """Replace NaN/inf by None and numpy scalars by Python ones, recursively."""
    import math

    import numpy as np

    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [_jsonable(v) for v in obj.tolist()]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, Path):
        return str(obj)
    return obj
