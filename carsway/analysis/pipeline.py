"""The analysis of one run: from a log to records, spectra, STFT, Sperling, episodes.

The story of :func:`analyze`:

1. walk the log block by block (bounded memory for long logs);
2. cut each block into whole 5 s records (GB/T 5599-2019) and compute the
   Sperling index per record at the full rate;
3. keep an anti-aliased decimated copy of every channel (default >= 50 Hz)
   for the swaying band: per-record dominant frequency and band power, the
   run's PSD, the STFT, swaying episodes and the bogie instability criterion;
4. attach position and speed to every record from the GPS track;
5. summarise.

Numbers never come from a record that contains a gap: such records are
marked invalid with the reason.
"""

from __future__ import annotations

import warnings
from typing import Callable

import numpy as np
import pandas as pd

from carsway.analysis.comfort import ComfortTracker
from carsway.analysis.config import AnalysisConfig
from carsway.analysis.result import AnalysisResult
from carsway.analysis.stream import RecordFramer, StreamDecimator, prefetch
from carsway.channels import parse_channel
from carsway.errors import AnalysisError, DataQualityWarning
from carsway.ingest.gpsalign import attach_gps
from carsway.ingest.registry import LogSource
from carsway.recording import QualityFinding, Recording
from carsway.signal import dominant, spectra, sperling

ProgressFn = Callable[[float, float], None]


class _RecordingSource(LogSource):
    """A LogSource over an in-memory Recording."""

    def __init__(self, recording: Recording):
        self._rec = recording
        self.path = recording.metadata.get("source", "<memory>")
        self.reader = None
        self.options = None

    def read(self) -> Recording:
        return self._rec

    def blocks(self, block_s: float):
        rec = self._rec
        n = max(1, int(round(block_s * rec.fs_hz)))
        for start in range(0, rec.n_samples, n):
            yield rec.slice_samples(start, start + n)


class _GpsAttacher:
    """Attach a separate GPS log to consecutive blocks with one alignment for the whole run.

    The clock offset (common UTC, explicit, or estimated) is decided on the
    first block by :func:`carsway.ingest.gpsalign.attach_gps`; later blocks
    get the same aligned track, so a long log is never re-aligned block by block.
    """

    def __init__(self, gps_log, offset_s):
        self.gps_log = gps_log
        self.offset_s = offset_s
        self.track = None

    def __call__(self, block: Recording) -> Recording:
        if self.track is None:
            out = attach_gps(block, self.gps_log, offset_s=self.offset_s)
            self.track = out.gps
            return out
        return block.with_gps(self.track)


def analyze(
    log: LogSource | Recording,
    config: AnalysisConfig | None = None,
    gps_log=None,
    gps_offset_s: float | None = None,
    progress: ProgressFn | None = None,
) -> AnalysisResult:
    """Analyse one run.

    Parameters
    ----------
    log : LogSource or Recording
        The accelerometer log (from :func:`carsway.ingest.open_log`) or a recording.
    config : AnalysisConfig
    gps_log : GpsLog, optional
        A separately recorded GPS log (the CLI's ``--gps``), aligned once for
        the whole run; ``None`` keeps the log's own GPS.
    gps_offset_s : float, optional
        Explicit GPS clock offset [s] (see :func:`carsway.ingest.gpsalign.attach_gps`).
    progress : callable(done_s, total_s), optional
        Called after every block.

    Returns
    -------
    AnalysisResult
    """
    config = config or AnalysisConfig()
    source = log if isinstance(log, LogSource) else _RecordingSource(log)
    state = _State(config)
    attach = _GpsAttacher(gps_log, gps_offset_s) if gps_log is not None else None
    for block in prefetch(source.blocks(config.block_records * config.record_s)):
        if attach is not None:
            block = attach(block)
        state.add_block(block)
        if progress is not None:
            progress(state.done_s, state.total_s)
    return state.finish()


class _State:
    """Accumulators of one streaming analysis."""

    def __init__(self, config: AnalysisConfig):
        self.config = config
        self.first: Recording | None = None
        self.last: Recording | None = None
        self.quality: dict[tuple, QualityFinding] = {}
        self.done_s = 0.0
        self.total_s = float("nan")
        self.sperling_refusal: dict[str, str] = {}
        self.rows: list[dict] = []

    # --- set-up on the first block -------------------------------------------------
    def _start(self, rec: Recording) -> None:
        cfg = self.config
        self.fs_hz = rec.fs_hz
        self.names = rec.channel_names
        self.rec_n = int(round(cfg.record_s * rec.fs_hz))
        if abs(self.rec_n / rec.fs_hz - cfg.record_s) > 0.5 / rec.fs_hz:
            raise AnalysisError(
                f"record length {cfg.record_s} s is not a whole number of samples at {rec.fs_hz} Hz"
            )
        self.framer = RecordFramer(self.rec_n)
        self.decim = {n: StreamDecimator(rec.fs_hz, cfg.series_fs_hz) for n in self.names}
        self.series_fs_hz = next(iter(self.decim.values())).fs_out_hz
        self.series: dict[str, list[np.ndarray]] = {n: [] for n in self.names}
        self.sperling_dir = {}
        for n in self.names:
            c = parse_channel(n)
            if c.body == "carbody" and c.axis in ("y", "z"):
                self.sperling_dir[n] = "lateral" if c.axis == "y" else "vertical"
        self._check_sperling_rate(rec.fs_hz)
        self.comfort = ComfortTracker(cfg, self.names, rec.fs_hz, self.rec_n)  # EN 12299 / ISO 2631
        for method, why in self.comfort.refusal.items():
            self._add_quality(QualityFinding("other", f"{method} comfort not evaluated: {why}"))
        self.t0 = rec.time_offset_s
        total = rec.metadata.get("duration_s")
        self.total_s = float(total) if total else float("nan")

    def _check_sperling_rate(self, fs_hz: float) -> None:
        cfg = self.config
        for name, direction in list(self.sperling_dir.items()):
            try:
                sperling.check_evaluation_band(cfg.sperling_band_hz or sperling.STANDARD_BAND_HZ, fs_hz)
            except AnalysisError as exc:
                self.sperling_refusal[name] = str(exc)
        if self.sperling_refusal:
            msg = next(iter(self.sperling_refusal.values()))
            self._add_quality(QualityFinding("sample_rate", f"Sperling index not evaluated: {msg}"))
            warnings.warn(f"Sperling index not evaluated: {msg}", DataQualityWarning, stacklevel=3)

    def _add_quality(self, finding: QualityFinding) -> None:
        key = (finding.kind, finding.message, finding.channel, finding.start_s)
        self.quality.setdefault(key, finding)

    # --- per block ----------------------------------------------------------------------
    def add_block(self, rec: Recording) -> None:
        if self.first is None:
            self.first = rec
            self._start(rec)
        elif rec.channel_names != self.names or rec.fs_hz != self.fs_hz:
            raise AnalysisError(
                f"{rec.metadata.get('source', 'log')}: channels or sample rate change within the log"
            )
        self.last = rec
        for f in rec.quality:
            self._add_quality(f)
        for n in self.names:
            self.series[n].append(self.decim[n].process(rec.channels[n]))
        first_record = self.framer.records_done
        frames = self.framer.push({n: rec.channels[n] for n in self.names})
        comfort_cols = self.comfort.push(rec.channels)  # the same records, weighted
        n_new = len(next(iter(frames.values())))
        if n_new:
            self._records(first_record, n_new, frames, comfort_cols)
        self.done_s = rec.time_offset_s + rec.duration_s - self.t0

    def _records(self, first: int, n_new: int, frames: dict[str, np.ndarray], comfort_cols=None) -> None:
        cfg = self.config
        start_s = self.t0 + (first + np.arange(n_new)) * cfg.record_s
        block = {"record": first + np.arange(n_new), "t_start_s": start_s,
                 "t_end_s": start_s + cfg.record_s}
        for name, recs in frames.items():
            valid = np.isfinite(recs).all(axis=1)
            block[f"{name}__valid"] = valid
            # rms and peak about the record mean (gravity and offsets removed), in passes over the
            # data without full-size temporaries: var = E[x^2] - E[x]^2 (float64; relative error
            # ~1e-12 even for a vertical channel carrying 9.81 m/s^2 of gravity)
            n = recs.shape[1]
            with np.errstate(invalid="ignore", over="ignore"):
                mean = recs.mean(axis=1)
                var = np.maximum(np.einsum("ij,ij->i", recs, recs) / n - mean**2, 0.0)
                peak = np.maximum(recs.max(axis=1) - mean, mean - recs.min(axis=1))
            block[f"{name}__rms_mps2"] = np.where(valid, np.sqrt(var), np.nan)
            block[f"{name}__peak_mps2"] = np.where(valid, peak, np.nan)
            if name in self.sperling_dir and name not in self.sperling_refusal:
                w = np.full(n_new, np.nan)
                if valid.any():
                    w[valid] = sperling.sperling_of_records(
                        recs[valid], self.fs_hz, self.sperling_dir[name],
                        method=cfg.sperling_method, band_hz=cfg.sperling_band_hz or sperling.STANDARD_BAND_HZ,
                    )
                block[f"{name}__sperling"] = w
        block.update(comfort_cols or {})
        self.rows.append(block)

    # --- after the last block ---------------------------------------------------------
    def finish(self) -> AnalysisResult:
        if self.first is None:
            raise AnalysisError("the log holds no samples")
        cfg = self.config
        windows = pd.DataFrame({k: np.concatenate([b[k] for b in self.rows]) for k in self.rows[0]}) \
            if self.rows else pd.DataFrame()
        if windows.empty:
            raise AnalysisError(
                f"the log is {self.done_s:.1f} s long, shorter than one {cfg.record_s:g} s record"
            )
        if self.framer.leftover_samples:
            self._add_quality(QualityFinding(
                "other", f"last {self.framer.leftover_samples / self.fs_hz:.2f} s do not fill a "
                f"{cfg.record_s:g} s record and are not evaluated", severity="info"))
        series = self._series_frame()
        self._sway_metrics(windows, series)
        self._attach_gps(windows)
        self._attach_gps(series, time_col="time_s")
        return AnalysisResult.build(
            windows=windows,
            series=series,
            series_fs_hz=self.series_fs_hz,
            recording=self.last,
            first=self.first,
            config=cfg,
            quality=list(self.quality.values()),
            sperling_refusal=self.sperling_refusal,
            comfort=self.comfort.info() if self.comfort.methods else None,
        )

    def _series_frame(self) -> pd.DataFrame:
        data = {n: np.concatenate(v) for n, v in self.series.items()}
        n = min(len(v) for v in data.values())
        data = {k: v[:n] for k, v in data.items()}
        delay = next(iter(self.decim.values())).delay_s
        t = self.t0 + np.arange(n) / self.series_fs_hz
        df = pd.DataFrame({"time_s": t, **data})
        if delay:
            # the causal filter delays the signal by `delay`: output k belongs to t_k - delay
            df["time_s"] = t - delay
        return df

    def _sway_metrics(self, windows: pd.DataFrame, series: pd.DataFrame) -> None:
        """Per-record dominant frequency and band power from the decimated copy."""
        cfg = self.config
        fs = self.series_fs_hz
        m = int(round(cfg.record_s * fs))
        t0 = series["time_s"].to_numpy()
        for name in self.names:
            x = series[name].to_numpy()
            # align decimated samples with records by time
            idx0 = np.searchsorted(t0, windows["t_start_s"].to_numpy() - 0.5 / fs)
            ok = idx0 + m <= len(x)
            recs = np.full((len(windows), m), np.nan)
            if ok.any():
                take = idx0[ok, None] + np.arange(m)[None, :]
                recs[ok] = x[take]
            valid = windows[f"{name}__valid"].to_numpy() & np.all(np.isfinite(recs), axis=1)
            dom = dominant.dominant_frequency_records(np.where(valid[:, None], recs, np.nan), fs,
                                                      band_hz=cfg.sway_band_hz)
            windows[f"{name}__dominant_freq_hz"] = dom["freq_hz"]
            windows[f"{name}__dominant_amp_mps2"] = dom["amplitude_mps2"]
            windows[f"{name}__prominence"] = dom["prominence"]
            windows[f"{name}__clear_peak"] = np.asarray(dom["is_clear"], dtype=bool) & valid
            windows[f"{name}__sway_band_power_m2ps4"] = np.where(
                valid, spectra.band_power(np.where(valid[:, None], recs, 0.0), fs, cfg.sway_band_hz),
                np.nan)

    def _attach_gps(self, df: pd.DataFrame, time_col: str | None = None) -> None:
        rec = self.last
        if time_col is None:
            t = 0.5 * (df["t_start_s"].to_numpy() + df["t_end_s"].to_numpy())
        else:
            t = df[time_col].to_numpy()
        at = rec.gps_at(t)
        df["latitude_deg"] = at["latitude_deg"]
        df["longitude_deg"] = at["longitude_deg"]
        df["speed_mps"] = at["speed_mps"]
        if time_col is None and rec.start_time_utc is not None:
            df.insert(3, "time_utc", rec.start_time_utc + pd.to_timedelta(df["t_start_s"], unit="s"))
        if time_col is None:
            df["distance_m"] = _cumulative_distance(rec, t)


def _cumulative_distance(rec: Recording, t: np.ndarray) -> np.ndarray:
    """Distance travelled [m] along the GPS track at times ``t`` (haversine between fixes)."""
    gps = rec.gps
    if gps is None or len(gps) < 2:
        return np.full(len(t), np.nan)
    ok = (np.asarray(gps.fix_quality) > 0) & np.isfinite(gps.latitude_deg) & np.isfinite(gps.longitude_deg)
    if ok.sum() < 2:
        return np.full(len(t), np.nan)
    lat = np.radians(np.asarray(gps.latitude_deg)[ok])
    lon = np.radians(np.asarray(gps.longitude_deg)[ok])
    tt = np.asarray(gps.time_s)[ok]
    # haversine, mean Earth radius 6371.0088 km (IUGG)
    dlat, dlon = np.diff(lat), np.diff(lon)
    a = np.sin(dlat / 2) ** 2 + np.cos(lat[:-1]) * np.cos(lat[1:]) * np.sin(dlon / 2) ** 2
    step = 2 * 6371008.8 * np.arcsin(np.sqrt(np.clip(a, 0, 1)))
    cum = np.concatenate([[0.0], np.cumsum(step)])
    at = rec.gps_at(t)
    d = np.interp(t, tt, cum)
    d[~np.isfinite(at["latitude_deg"])] = np.nan
    return d
