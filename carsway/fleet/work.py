"""The fleet's work unit: one log in, a small summary and its windows table out.

:func:`analyze_task` is a pure, picklable, module-level function, so the
local process pool and a Dask cluster run exactly the same code; it never
raises for a bad log (the error becomes the outcome) and it writes nothing
(the driver writes the dataset, so a task that runs twice - Dask reschedules
the tasks of a lost worker - can never write a result twice).

Fleet columns added to every windows table (the same in every file, so a
dataset of logs with different channel sets still has one common schema):

=======================  =====================================================
``log_id``               the log's key (16 hex digits of its path hash)
``source``               the log's path
``sperling_lateral``     lateral Sperling index of the first carbody lateral channel
``sperling_vertical``    vertical Sperling index of the first carbody vertical channel
``sway_rms_mps2``        rms [m/s^2] in the swaying band (square root of the band power)
``sway_freq_hz``         dominant frequency [Hz] in the swaying band of the record
``sway_in_episode``      the record's centre lies in a swaying episode
=======================  =====================================================
"""

from __future__ import annotations

import os
import socket
import sys
import time
import traceback
import warnings
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from carsway.channels import channels_of
from carsway.errors import CarswayError
from carsway.fleet.settings import FleetSettings, content_hash, file_stamp

#: Channel-independent columns every fleet windows table has, with their Arrow types.
CORE_COLUMNS: dict[str, str] = {
    "log_id": "string",
    "source": "string",
    "record": "int64",
    "t_start_s": "float64",
    "t_end_s": "float64",
    "time_utc": "timestamp[us, tz=UTC]",
    "latitude_deg": "float64",
    "longitude_deg": "float64",
    "speed_mps": "float64",
    "distance_m": "float64",
    "sperling_lateral": "float64",
    "sperling_vertical": "float64",
    "sway_rms_mps2": "float64",
    "sway_freq_hz": "float64",
    "sway_in_episode": "bool",
}

#: Longest list of warning messages kept per log.
MAX_WARNINGS = 5


@dataclass(frozen=True)
class LogTask:
    """One log to analyse (everything a worker needs; small and picklable).

    Attributes
    ----------
    path : str
    key : str
        :func:`~carsway.fleet.settings.log_key` of the path.
    settings : FleetSettings
    known_hash : str or None
        Content hash of the version already in the dataset with these
        settings; the worker skips the log if its bytes still hash to it.
    """

    path: str
    key: str
    settings: FleetSettings
    known_hash: str | None = None


@dataclass(frozen=True)
class LogOutcome:
    """What a worker returns for one log.

    ``status`` is ``"done"`` (``windows`` is an Arrow table), ``"skipped"``
    (the bytes still hash to the task's ``known_hash``: nothing analysed) or
    ``"failed"`` (``error`` is one line; ``error_type`` the exception class;
    ``internal`` is true for an unexpected exception, i.e. a bug, with
    ``traceback``).  ``content_hash`` is that of the bytes analysed (empty if
    the log could not be read).
    """

    key: str
    path: str
    status: str
    content_hash: str = ""
    vehicle: str | None = None
    date: str | None = None
    summary: dict = field(default_factory=dict)
    windows: object = None
    error: str | None = None
    error_type: str | None = None
    internal: bool = False
    traceback: str | None = None
    elapsed_s: float = 0.0
    worker: str = ""
    peak_rss_mb: float = float("nan")


def _worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _peak_rss_mb() -> float:
    """Peak resident memory [MB] of this process (Linux reports kB, macOS bytes; NaN on Windows)."""
    try:
        import resource
    except ImportError:
        return float("nan")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024 * 1024) if sys.platform == "darwin" else peak / 1024


def analyze_task(task: LogTask) -> LogOutcome:
    """Analyse one log; never raises for a bad log.

    Parameters
    ----------
    task : LogTask

    Returns
    -------
    LogOutcome
        ``done`` with the windows table and summary, or ``failed`` with the
        one-line error (a :class:`~carsway.errors.CarswayError` message, or
        ``internal error: <type>: <message>`` for anything else).
    """
    from carsway.analysis import analyze
    from carsway.ingest import open_log

    t0 = time.perf_counter()
    base = dict(key=task.key, path=task.path, worker=_worker_id())
    chash = ""
    hasher = None
    try:
        # hashing here, not in the driver: it is spread over the workers with the analysis
        stamp = file_stamp(task.path)
        if task.known_hash is not None:  # a re-run: the hash decides whether to analyse at all
            chash = content_hash(task.path)
            if chash == task.known_hash:
                return LogOutcome(status="skipped", content_hash=chash, elapsed_s=time.perf_counter() - t0,
                                  **base)
        else:  # a new log: hash on a second thread while analysing (hashlib releases the GIL)
            hasher = _BackgroundHash(task.path)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            s = task.settings
            source = open_log(task.path, format=s.fmt, options=s.options)
            result = analyze(source, s.config)
        if hasher is not None:
            chash, hasher = hasher.result(), None
        if file_stamp(task.path) != stamp:
            raise CarswayError(f"{task.path}: the log changed while the fleet run was analysing it; "
                               "run again to analyse the new version")
        arrays = _column_arrays(result.windows)
        cols = fleet_columns(result, arrays)
        summary = log_summary(result, cols, [str(w.message) for w in caught])
        table = fleet_table(result, cols, task.key, task.path, arrays)
    except CarswayError as exc:
        chash = chash or _settle(hasher)
        return LogOutcome(status="failed", error=_one_line(str(exc)), error_type=type(exc).__name__,
                          content_hash=chash, elapsed_s=time.perf_counter() - t0, peak_rss_mb=_peak_rss_mb(),
                          **base)
    except MemoryError:
        return LogOutcome(status="failed", error="out of memory while analysing this log; use fewer "
                          "--jobs or workers with more memory", error_type="MemoryError", content_hash=chash,
                          elapsed_s=time.perf_counter() - t0, peak_rss_mb=_peak_rss_mb(), **base)
    except Exception as exc:  # a bug in carsway: recorded, never allowed to stop the fleet
        chash = chash or _settle(hasher)
        return LogOutcome(status="failed", error=_one_line(f"internal error: {type(exc).__name__}: {exc}"),
                          error_type=type(exc).__name__, internal=True, content_hash=chash,
                          traceback=traceback.format_exc()[-4000:],
                          elapsed_s=time.perf_counter() - t0, peak_rss_mb=_peak_rss_mb(), **base)
    return LogOutcome(status="done", vehicle=summary["vehicle"], date=summary["date"], summary=summary,
                      windows=table, content_hash=chash, elapsed_s=time.perf_counter() - t0,
                      peak_rss_mb=_peak_rss_mb(), **base)


class _BackgroundHash:
    """:func:`~carsway.fleet.settings.content_hash` of a file on a thread of its own.

    SHA-256 of a 3.5 MB log costs 2.7 ms, 3.4 % of its analysis; hashlib and
    file reads release the GIL, so on a spare core this costs no wall time.
    """

    def __init__(self, path: str):
        import threading

        self._value: str | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, args=(path,), name="carsway-hash", daemon=True)
        self._thread.start()

    def _run(self, path: str) -> None:
        try:
            self._value = content_hash(path)
        except BaseException as exc:  # re-raised in the analysing thread by result()
            self._error = exc

    def result(self) -> str:
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._value


def _settle(hasher) -> str:
    """The background hash after a failure, or "" if the log could not be hashed either."""
    if hasher is None:
        return ""
    try:
        return hasher.result()
    except Exception:
        return ""


def _one_line(text: str) -> str:
    return " ".join(text.split())[:500]


def _primary(names, axis) -> str | None:
    found = channels_of(names, body="carbody", axis=axis)
    return found[0] if found else None


def _column_arrays(w: pd.DataFrame) -> dict:
    """``{name: 1-D array}`` of a frame's columns.

    pandas' per-column ``w[name]`` costs ~35 us (1.5 ms for a windows table,
    1.5 % of a 10-minute log's analysis); the block manager's column views
    cost a fifth of that.  ``column_arrays`` is not public API, hence the
    fallback.
    """
    names = w.columns.tolist()  # one call: iterating pandas' Arrow-backed string index costs ~5 us a name
    arrays = getattr(getattr(w, "_mgr", None), "column_arrays", None)
    if arrays is not None and len(arrays) == len(names) and len(set(names)) == len(names):
        return dict(zip(names, arrays))
    return {c: w[c].array for c in names}


def fleet_columns(result, arrays: dict | None = None) -> dict[str, np.ndarray]:
    """The channel-independent fleet columns of a result as NumPy arrays (no ``log_id``/``source``)."""
    w = result.windows
    arrays = arrays if arrays is not None else _column_arrays(w)
    names = result.channel_names
    lat, vert = _primary(names, "y"), _primary(names, "z")
    n = len(w)

    def col(name):
        return np.asarray(arrays[name], dtype=float) if name is not None and name in arrays else np.full(n, np.nan)

    power = col(f"{lat}__sway_band_power_m2ps4" if lat else None)
    mid = 0.5 * (col("t_start_s") + col("t_end_s"))
    in_ep = np.zeros(n, dtype=bool)
    for e in (result.summary["channels"].get(lat, {}).get("episodes") or []) if lat else []:
        in_ep |= (mid >= e["start_s"]) & (mid <= e["end_s"])
    return {
        "record": np.asarray(arrays["record"], dtype=np.int64),
        "t_start_s": col("t_start_s"),
        "t_end_s": col("t_end_s"),
        "latitude_deg": col("latitude_deg"),
        "longitude_deg": col("longitude_deg"),
        "speed_mps": col("speed_mps"),
        "distance_m": col("distance_m"),
        "sperling_lateral": col(f"{lat}__sperling" if lat else None),
        "sperling_vertical": col(f"{vert}__sperling" if vert else None),
        "sway_rms_mps2": np.sqrt(np.clip(power, 0.0, None)),
        "sway_freq_hz": col(f"{lat}__dominant_freq_hz" if lat else None),
        "sway_in_episode": in_ep,
    }


def fleet_table(result, cols: dict[str, np.ndarray], key: str, source: str, arrays: dict | None = None):
    """The windows as an Arrow table: :data:`CORE_COLUMNS` (fixed types) then the per-channel columns.

    Built from NumPy arrays column by column (no pandas round trip: this
    runs once per log and must stay a small fraction of the analysis).  A
    value that could not be computed (NaN) is stored as null, so that SQL
    engines (DuckDB) skip it in aggregates as pandas does.
    """
    import pyarrow as pa

    w = result.windows
    source_cols = arrays if arrays is not None else _column_arrays(w)
    n = len(w)
    types = core_schema()
    out = {"log_id": pa.array([key] * n, pa.string()), "source": pa.array([str(source)] * n, pa.string())}
    for name in CORE_COLUMNS:
        if name in out:
            continue
        if name == "time_utc":
            if "time_utc" in source_cols:
                out[name] = pa.array(source_cols["time_utc"]).cast(types.field(name).type)
            else:  # a log without absolute time keeps the column (all null), for one schema
                out[name] = pa.nulls(n, types.field(name).type)
        else:
            out[name] = pa.array(cols[name], types.field(name).type, from_pandas=True)
    for c, values in source_cols.items():
        if c not in out:
            out[c] = pa.array(values, from_pandas=True)
    return pa.table(out)


def core_schema():
    """Arrow schema of :data:`CORE_COLUMNS`."""
    import pyarrow as pa

    types = {"string": pa.string(), "int64": pa.int64(), "float64": pa.float64(), "bool": pa.bool_(),
             "timestamp[us, tz=UTC]": pa.timestamp("us", tz="UTC")}
    return pa.schema([(k, types[v]) for k, v in CORE_COLUMNS.items()])


def _stats(values: np.ndarray) -> dict:
    v = values[np.isfinite(values)]
    if not len(v):
        return {"n": 0}
    return {"n": int(len(v)), "mean": float(v.mean()), "p95": float(np.percentile(v, 95)),
            "max": float(v.max())}


def _range(values: np.ndarray):
    v = values[np.isfinite(values)]
    return [float(v.min()), float(v.max())] if len(v) else None


def log_summary(result, cols: dict[str, np.ndarray], warning_messages: list[str]) -> dict:
    """The small per-log summary kept in the manifest (JSON-able)."""
    s = result.summary
    rec = s["recording"]
    md = {k: str(v) for k, v in (rec.get("metadata") or {}).items()}
    start = rec.get("start_time_utc")
    t0 = pd.Timestamp(start).tz_convert("UTC") if start else None
    lat = _primary(result.channel_names, "y")
    valid = np.isfinite(cols["sway_rms_mps2"])
    dist, speed = cols["distance_m"], cols["speed_mps"]
    sway = dict(s.get("swaying") or {})
    sway["share"] = float(cols["sway_in_episode"][valid].mean()) if valid.any() else None
    sway["rms_mps2_mean"] = float(cols["sway_rms_mps2"][valid].mean()) if valid.any() else None
    return {
        "vehicle": md.get("vehicle") or None,
        "date": t0.strftime("%Y-%m-%d") if t0 is not None else None,
        "start_time_utc": start,
        "duration_s": rec.get("duration_s"),
        "fs_hz": rec.get("fs_hz"),
        "channels": list(rec.get("channels") or []),
        "n_records": int(len(cols["record"])),
        "metadata": md,
        "lateral_channel": lat,
        "distance_m": float(np.nanmax(dist)) if np.isfinite(dist).any() else None,
        "speed_max_mps": float(np.nanmax(speed)) if np.isfinite(speed).any() else None,
        "latitude_range_deg": _range(cols["latitude_deg"]),
        "sperling_lateral": _stats(cols["sperling_lateral"]),
        "sperling_vertical": _stats(cols["sperling_vertical"]),
        "swaying": sway,
        "episodes": _episodes(s, lat, cols, t0),
        "n_quality_findings": len(s.get("data_quality") or []),
        "warnings": warning_messages[:MAX_WARNINGS],
        "n_warnings": len(warning_messages),
    }


def _episodes(s: dict, lat: str | None, cols: dict[str, np.ndarray], t0) -> list[dict]:
    """Episodes of the primary lateral channel with their mean position and speed."""
    if lat is None:
        return []
    mid = 0.5 * (cols["t_start_s"] + cols["t_end_s"])
    out = []
    for e in s["channels"].get(lat, {}).get("episodes") or []:
        inside = (mid >= e["start_s"]) & (mid <= e["end_s"])
        d = {"channel": lat, "start_s": e["start_s"], "end_s": e["end_s"], "duration_s": e["duration_s"],
             "dominant_freq_hz": e["dominant_freq_hz"], "peak_mps2": e["peak_mps2"], "rms_mps2": e["rms_mps2"],
             "peak_sperling": e.get("peak_sperling"),
             # t0 is the UTC time of recording time 0 (the analysis' time_utc = t0 + t_start_s)
             "start_utc": (t0 + pd.to_timedelta(e["start_s"], unit="s")).isoformat() if t0 is not None else None}
        for key in ("latitude_deg", "distance_m", "speed_mps"):
            v = cols[key][inside]
            v = v[np.isfinite(v)]
            d[f"{key}_mean"] = float(v.mean()) if len(v) else None
        out.append(d)
    return out
