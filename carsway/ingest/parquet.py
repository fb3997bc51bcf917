"""Apache Parquet logs (pyarrow), whole or streamed in row-group batches.

Layout: one time column (``timestamp[ns|us|ms]`` with or without time zone,
int64 epoch or relative numbers, or float seconds) and one float column per
acceleration channel, named canonically or recognisably (see
:mod:`carsway.ingest.columns`); optional GPS columns (``latitude``,
``longitude``, ``speed`` ...) that are null except at GPS fixes.  Metadata may
sit in the Parquet key-value metadata under ``b"carsway"`` as JSON::

    {"vehicle": "original", "car": "3", "car_position": "head",
     "accel_unit": "m/s^2", "speed_unit": "km/h", "fs_hz": 1000}

``read`` loads the needed columns with ``pyarrow.parquet`` (multi-threaded,
no pandas, float64 arrays straight from Arrow) and goes through the same
checks as every reader.  ``open`` returns a :class:`ParquetSource` whose
``blocks(block_s)`` reads batch by batch, so an 8-hour log never has to fit
in memory.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from carsway.errors import DataQualityWarning, IngestError
from carsway.ingest.columns import mapping_findings, plan_columns, resolve_accel_units
from carsway.ingest.common import merge_metadata, recording_from_columns, track_from_columns
from carsway.ingest.registry import LogSource, Reader, ReadOptions, register
from carsway.ingest.timebase import GAP_FACTOR, StreamGrid, _rate_findings, parse_time, stream_rate
from carsway.recording import GpsTrack, QualityFinding, Recording

#: Rows per batch when streaming.
BATCH_ROWS = 1 << 18


def sniff_parquet(path: Path, head: bytes) -> bool:
    """Parquet files start (and end) with the magic bytes ``PAR1``."""
    return head[:4] == b"PAR1"


def _open(path: Path, streaming: bool = False):
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        # pre-buffering reads ahead whole column chunks; when streaming it makes the
        # peak memory grow with the file (measured: +240 MB vs +130 MB on a 2 h log)
        return pq.ParquetFile(path, pre_buffer=not streaming)
    except (pa.ArrowException, OSError, ValueError) as exc:
        msg = str(exc).strip().splitlines()[0][:160] if str(exc).strip() else type(exc).__name__
        raise IngestError(f"{path}: not a readable Parquet file ({msg}); it may be truncated") from None


def _file_metadata(pf, source: str) -> dict:
    meta = pf.schema_arrow.metadata or {}
    raw = meta.get(b"carsway")
    if not raw:
        return {}
    try:
        md = json.loads(raw)
    except (ValueError, UnicodeDecodeError):
        warnings.warn(f"{source}: the Parquet key-value metadata 'carsway' is not JSON; ignored (carsway "
                      "reads its settings from it: re-write the file or drop the key)", DataQualityWarning)
        return {}
    return md if isinstance(md, dict) else {}


def _options_from_metadata(md: dict, options: ReadOptions) -> ReadOptions:
    from carsway.ingest.columns import normalise_unit

    kw = {}
    if options.accel_unit is None and md.get("accel_unit"):
        kw["accel_unit"] = normalise_unit(str(md["accel_unit"]))
    if options.speed_unit is None and md.get("speed_unit"):
        kw["speed_unit"] = normalise_unit(str(md["speed_unit"]))
    return replace(options, **kw) if kw else options


def _log_metadata(md: dict) -> dict:
    skip = {"accel_unit", "speed_unit", "fs_hz", "fs", "channels", "start_time_utc"}
    return {k: v for k, v in md.items() if k not in skip and not isinstance(v, (dict, list))}


def _to_numpy(col):
    import pyarrow as pa

    t = col.type
    if pa.types.is_timestamp(t):
        if t.tz is None:
            pass
        return col.cast(pa.timestamp("ns", tz=t.tz)).to_numpy()
    if pa.types.is_integer(t) and col.null_count == 0:
        return col.to_numpy()
    if pa.types.is_integer(t) or pa.types.is_floating(t) or pa.types.is_decimal(t):
        if t != pa.float64():
            col = col.cast(pa.float64())
        return col.to_numpy()  # nulls -> NaN
    if pa.types.is_boolean(t):
        return col.cast(pa.float64()).to_numpy()
    return col.to_numpy()


def _naive_finding(pf, time_col, source):
    import pyarrow as pa

    t = pf.schema_arrow.field(time_col).type
    if pa.types.is_timestamp(t) and t.tz is None:
        msg = (f"{source}: time column {time_col!r} is a timestamp without time zone; assumed UTC")
        warnings.warn(msg, DataQualityWarning, stacklevel=3)
        return [QualityFinding("units_assumed", msg)]
    return []


def read_parquet_log(path, options: ReadOptions | None = None):
    """Read a Parquet log whole: a :class:`Recording` or, if it holds only GPS, a GpsLog."""
    options = options or ReadOptions()
    path = Path(path)
    source = str(path)
    pf = _open(path)
    md = _file_metadata(pf, source)
    options = _options_from_metadata(md, options)
    names = pf.schema_arrow.names
    plan = plan_columns(names, options, source)
    needed = ([plan.time] if plan.time else []) + [c.source for c in plan.channels] + list(plan.gps.values())
    import pyarrow as pa

    try:
        table = pf.read(columns=needed, use_threads=True)
    except (pa.ArrowException, OSError) as exc:
        raise IngestError(f"{source}: Parquet data cannot be read ({str(exc).splitlines()[0][:160]}); "
                          f"the file may be truncated or corrupt") from None
    columns = {name: _to_numpy(table.column(name)) for name in needed}
    del table
    found = tuple(_naive_finding(pf, plan.time, source)) if plan.time else ()
    out = recording_from_columns(
        columns, source=source, options=options, reader="parquet", plan=plan,
        metadata=_log_metadata(md), findings=found,
        history=(f"{pf.metadata.num_rows} rows in {pf.metadata.num_row_groups} row group(s)",),
    )
    start = _metadata_start(md, source)
    if start is not None and getattr(out, "start_time_utc", 1) is None:
        out = replace(out, start_time_utc=start).with_history(
            f"start time {start.isoformat()} from the file's carsway metadata (relative time column)")
    return out


def _metadata_start(md: dict, source: str):
    """``start_time_utc`` of the carsway metadata (UTC of relative time 0), if any."""
    raw = md.get("start_time_utc")
    if not raw:
        return None
    import pandas as pd

    try:
        ts = pd.Timestamp(raw)
    except (ValueError, TypeError):
        raise IngestError(f"{source}: metadata start_time_utc {raw!r} is not an ISO 8601 time") from None
    return ts.tz_localize("UTC") if ts.tzinfo is None else ts.tz_convert("UTC")


class ParquetSource(LogSource):
    """A Parquet log read block by block (row-group batches, constant memory).

    ``blocks(block_s)`` yields :class:`Recording` s of ``round(block_s * fs)``
    samples (the last may be shorter) with ``time_offset_s`` set, each with the
    whole GPS track, the file-level findings (units, mapping, sample rate) and
    the gaps found so far.  Time-stamp checks are those of the whole-file
    reader, except that time going backwards cannot be sorted.  After the last
    block, :attr:`quality` holds every finding.
    """

    def __init__(self, path: Path, reader: Reader, options: ReadOptions):
        super().__init__(path, reader, options)
        self.source = str(self.path)
        self.pf = _open(self.path, streaming=True)
        md = _file_metadata(self.pf, self.source)
        self.options = _options_from_metadata(md, options)
        self.plan = plan_columns(self.pf.schema_arrow.names, self.options, self.source)
        if not self.plan.has_accel:
            raise IngestError(f"{self.source}: no acceleration columns to stream "
                              f"(columns {self.pf.schema_arrow.names}); use read() for a GPS-only file")
        if self.plan.time is None:
            raise IngestError(f"{self.source}: no time column found (columns are "
                              f"{self.pf.schema_arrow.names}); name it with --time-column")
        self.metadata = merge_metadata(_log_metadata(md), self.options, self.source)
        self._meta_start = _metadata_start(md, self.source)
        self._init_from_first_batch(md)

    def _batches(self, columns, batch_rows=BATCH_ROWS):
        import pyarrow as pa

        try:
            for b in self.pf.iter_batches(batch_size=batch_rows, columns=columns, use_threads=True):
                yield b
        except (pa.ArrowException, OSError) as exc:
            raise IngestError(f"{self.source}: Parquet data cannot be read "
                              f"({str(exc).splitlines()[0][:160]}); the file may be truncated") from None

    def _init_from_first_batch(self, md):
        cols = [self.plan.time] + [c.source for c in self.plan.channels]
        first = next(self._batches(cols, min(BATCH_ROWS, 1 << 20)), None)
        if first is None or first.num_rows == 0:
            raise IngestError(f"{self.source}: no rows of data")
        raw_t = _to_numpy(first.column(0))
        self.axis = parse_time(raw_t, self.options.time_unit if self.options.time_unit != "auto"
                               else self.plan.units.get("time", "auto"), self.source, self.plan.time)
        fs_meta = md.get("fs_hz") or md.get("fs")
        fs, med, lattice = stream_rate(self.axis.time_s, self.options.fs_hz)
        self.fs_hz, self.median_dt = fs, med
        raw = {c.channel: c.sign * _to_numpy(first.column(i + 1)).astype(float)
               for i, c in enumerate(self.plan.channels)}
        self.factors, unit_findings = resolve_accel_units(
            raw, {c.channel: c.unit for c in self.plan.channels}, self.options.accel_unit, self.source)
        self.base_findings = (list(self.axis.findings) + mapping_findings(self.plan, self.source)
                              + unit_findings + _naive_finding(self.pf, self.plan.time, self.source)
                              + _rate_findings(fs, 1 / med, f"{self.source}: "))
        self.history = [f"read {self.source} (parquet, streamed in batches of {BATCH_ROWS} rows; "
                        f"{self.axis.note})",
                        f"sample rate {fs:.6g} Hz from the median time step of the first "
                        f"{first.num_rows} rows" + ("" if lattice else "; irregular stamps "
                                                    "linearly interpolated")]
        if fs_meta and abs(float(fs_meta) - fs) > 1e-6 * fs:
            self.base_findings.append(QualityFinding(
                "sample_rate", f"{self.source}: metadata says {float(fs_meta):g} Hz but the time "
                f"stamps give {fs:.6g} Hz; the time stamps are used"))
        self.gps = self._read_gps()

    def _read_gps(self) -> GpsTrack | None:
        g = self.plan.gps
        if not self.plan.has_gps:
            return None
        cols = [self.plan.time] + [g[k] for k in ("latitude", "longitude", "speed", "fix_quality",
                                                  "altitude") if k in g]
        parts: dict[str, list] = {k: [] for k in cols}
        for b in self._batches(cols):
            lat = b.column(1)
            keep = lat.is_valid() if lat.null_count else None
            if keep is not None:
                b = b.filter(keep)
            for i, k in enumerate(cols):
                parts[k].append(_to_numpy(b.column(i)))
        arr = {k: np.concatenate(v) if v else np.empty(0) for k, v in parts.items()}
        t = self.axis.convert(arr[self.plan.time])
        speed = arr.get(g.get("speed")) if "speed" in g else None
        track = track_from_columns(t, arr[g["latitude"]], arr[g["longitude"]], speed,
                                   arr.get(g.get("fix_quality")), arr.get(g.get("altitude")),
                                   source=self.source, dense_fs_hz=self.fs_hz)
        if track is not None and "speed" in g:
            from carsway.ingest.columns import speed_to_mps

            unit = self.options.speed_unit or self.plan.units.get("speed")
            ref = None
            if unit is None:
                from carsway.ingest.common import _reference_speed

                ref = _reference_speed(track)
            sp, sf = speed_to_mps(track.speed_mps, unit, self.source, ref)
            self.base_findings += sf
            track = replace(track, speed_mps=sp)
        if track is not None and self.options.gps_offset_s:
            track = track.shifted(self.options.gps_offset_s)
        return track

    def read(self) -> Recording:
        rec = read_parquet_log(self.path, self.options)
        self.quality = tuple(rec.quality)
        return rec

    def blocks(self, block_s: float):
        n_block = max(1, int(round(block_s * self.fs_hz)))
        grid = StreamGrid(self.fs_hz, GAP_FACTOR * self.median_dt, self.source)
        cols = [self.plan.time] + [c.source for c in self.plan.channels]
        names = [c.channel for c in self.plan.channels]
        signs = [c.sign * self.factors[c.channel] for c in self.plan.channels]
        buf = {n: [] for n in names}
        self._nan = {n: 0 for n in names}
        self._held, self._rows, self._last = 0, 0, None
        buffered = 0
        emitted = 0
        start = None
        if self.axis.start_time_utc is not None:
            start = self.axis.start_time_utc
        else:
            start = self._meta_start

        def make(chs, offset_samples):
            a = offset_samples / self.fs_hz
            e = a + len(next(iter(chs.values()))) / self.fs_hz
            gaps = [f for f in grid.findings if f.start_s is not None and f.start_s < e and f.end_s > a]
            rec = Recording(
                fs_hz=self.fs_hz, channels=chs, start_time_utc=start,
                time_offset_s=offset_samples / self.fs_hz, gps=self.gps, metadata=self.metadata,
                quality=tuple(self.base_findings) + tuple(gaps), history=tuple(self.history))
            return rec

        for b in self._batches(cols):
            t = self.axis.convert(_to_numpy(b.column(0)))
            data = {n: _to_numpy(b.column(i + 1)) * s for i, (n, s) in enumerate(zip(names, signs))}
            self._count_values(data)
            out = grid.push(t, data)
            m = len(out[names[0]])
            for n in names:
                buf[n].append(out[n])
            buffered += m
            while buffered >= n_block:
                chs, rest = {}, {}
                for n in names:
                    cat = np.concatenate(buf[n]) if len(buf[n]) > 1 else buf[n][0]
                    chs[n] = cat[:n_block]
                    rest[n] = [cat[n_block:]]
                buf = rest
                buffered -= n_block
                yield make(chs, emitted)
                emitted += n_block
        if buffered:
            chs = {n: np.concatenate(buf[n]) for n in names}
            yield make(chs, emitted)
        self._finish(grid)

    def _count_values(self, data: dict) -> None:
        same = None
        for n, v in data.items():
            self._nan[n] += int(np.count_nonzero(~np.isfinite(v)))
            prev = np.concatenate(([self._last[n]], v[:-1])) if self._last else v[:-1]
            cur = v if self._last else v[1:]
            s = cur == prev
            same = s if same is None else same & s
        self._held += int(np.count_nonzero(same)) if same is not None else 0
        self._rows += len(next(iter(data.values())))
        self._last = {n: v[-1] for n, v in data.items()} if len(next(iter(data.values()))) else self._last

    def _finish(self, grid: StreamGrid) -> None:
        from carsway.ingest.timebase import HOLD_SHARE

        extra = []
        for n, k in self._nan.items():
            if k:
                extra.append(QualityFinding("nan", f"{self.source}: {n}: {k} empty or NaN (or infinite) cell(s); "
                                            f"left as NaN", channel=n, count=k))
        if self._rows > 1 and self._held / (self._rows - 1) > HOLD_SHARE:
            share = self._held / (self._rows - 1)
            extra.append(QualityFinding("duplicate_samples", f"{self.source}: {share:.0%} of the rows "
                                        f"repeat the previous row exactly (sample-and-hold?)"))
        self.quality = (tuple(self.base_findings) + tuple(grid.findings)
                        + tuple(grid.summary_findings()) + tuple(extra))
        if grid.n_gaps:
            warnings.warn(f"{self.source}: {grid.n_gaps} gap(s) in the log; left as NaN",
                          DataQualityWarning, stacklevel=3)


def open_parquet_log(path, options: ReadOptions | None = None) -> ParquetSource:
    """Open a Parquet log for block-wise reading (see :class:`ParquetSource`)."""
    return ParquetSource(Path(path), READER, options or ReadOptions())


READER = register(Reader(
    name="parquet",
    description="Apache Parquet table (time + channels [+ GPS]); streamed in row-group batches",
    kind="both",
    suffixes=(".parquet", ".pq"),
    sniff=sniff_parquet,
    read=read_parquet_log,
    open=open_parquet_log,
    priority=50,
))
