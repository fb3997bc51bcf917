"""AnalysisResult: what one analysed run holds, its summary and its files.

Files written by :meth:`AnalysisResult.write` (schema in ``docs/analyze-output.md``):

* ``summary.json``  - per channel dominant frequency, Sperling statistics,
  episodes, bogie criterion, data-quality findings (schema ``carsway.analyze/1``);
* ``windows.parquet`` - one row per 5 s record: time, latitude, longitude,
  speed, distance and every metric (columns ``<channel>__<metric>``);
* ``series.parquet`` - the decimated channels with position and speed (for
  figures, comparisons and ``carsway report`` without recomputation);
* ``psd.parquet`` - Welch PSD of every channel over the valid part of the run.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from carsway import __version__
from carsway.channels import channels_of, parse_channel
from carsway.errors import AnalysisError, IngestError
from carsway.outputs import write_json_atomic, write_parquet_atomic
from carsway.signal import criteria, dominant, episodes, spectra, sperling
from carsway.analysis.comfort import channel_comfort, comfort_summary

SCHEMA = "carsway.analyze/1"


@dataclass(frozen=True)
class AnalysisResult:
    """One analysed run.

    Attributes
    ----------
    windows : DataFrame
        One row per evaluation record (see module docstring).
    series : DataFrame
        Decimated channels with ``time_s``, ``latitude_deg``, ``longitude_deg``, ``speed_mps``.
    series_fs_hz : float
    psd : DataFrame
        ``freq_hz`` and one PSD column per channel [(m/s^2)^2/Hz].
    summary : dict
        The content of ``summary.json``.
    stft, focus : dict
        STFT and enlarged-window spectrum of the carbody lateral channels (for the figures;
        computed on first use, so a run without figures does not pay for them).
    """

    windows: pd.DataFrame
    series: pd.DataFrame
    series_fs_hz: float
    psd: pd.DataFrame
    summary: dict
    _figure_views: dict = field(default_factory=dict, repr=False, compare=False)  # filled on first use

    @property
    def stft(self) -> dict:
        return self._views_for_figures()["stft"]

    @property
    def focus(self) -> dict:
        return self._views_for_figures()["focus"]

    def _views_for_figures(self) -> dict:
        if not self._figure_views:
            self._figure_views.update(_views(self.windows, self.series, self.series_fs_hz, self.summary))
        return self._figure_views

    # --- construction ---------------------------------------------------------------------
    @classmethod
    def build(cls, windows, series, series_fs_hz, recording, first, config, quality, sperling_refusal,
              comfort=None):
        names = [c for c in series.columns if c not in ("time_s", "latitude_deg", "longitude_deg", "speed_mps")]
        psd, psd_info, psd_results = _run_psd(series, series_fs_hz, names, config)
        channels = {}
        for n in names:
            channels[n] = _channel_summary(n, windows, series, series_fs_hz, psd_results.get(n), config,
                                           sperling_refusal)
            if comfort:  # EN 12299 / ISO 2631 section values (carsway.analysis.comfort)
                channels[n]["comfort"] = channel_comfort(n, windows, comfort, config.record_s)
        summary = {
            "schema": SCHEMA,
            "carsway_version": __version__,
            "recording": _recording_summary(recording, first, windows, series_fs_hz),
            "settings": config.to_dict(),
            "channels": channels,
            "swaying": _swaying_summary(channels, windows),
            "psd": psd_info,
            "data_quality": [f.to_dict() for f in quality],
            "history": list(recording.history),
        }
        if comfort:
            summary["comfort"] = comfort_summary(windows, comfort, names, config.record_s)
        return cls(windows=windows, series=series, series_fs_hz=series_fs_hz, psd=psd, summary=summary)

    # --- files ------------------------------------------------------------------------------
    def write(self, out_dir: Path | str) -> dict[str, Path]:
        """Write the machine-readable files into ``out_dir`` (which must exist)."""
        out = Path(out_dir)
        paths = {
            "summary": write_json_atomic(out / "summary.json", self.summary),
            "windows": write_parquet_atomic(out / "windows.parquet", self.windows),
            "series": write_parquet_atomic(out / "series.parquet", self.series),
            "psd": write_parquet_atomic(out / "psd.parquet", self.psd),
        }
        return paths

    @classmethod
    def load(cls, out_dir: Path | str) -> "AnalysisResult":
        """Read a result written by :meth:`write` (for ``carsway report`` and comparisons)."""
        out = Path(out_dir)
        try:
            summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise IngestError(f"{out}: no summary.json; is this a carsway analyze output folder?") from None
        except json.JSONDecodeError as exc:
            raise IngestError(f"{out / 'summary.json'} line {exc.lineno}: not valid JSON ({exc.msg})") from None
        if summary.get("schema") != SCHEMA:
            raise IngestError(f"{out / 'summary.json'}: schema {summary.get('schema')!r}, expected {SCHEMA!r}")
        try:
            windows = pd.read_parquet(out / "windows.parquet")
            series = pd.read_parquet(out / "series.parquet")
            psd = pd.read_parquet(out / "psd.parquet")
        except (OSError, ValueError) as exc:
            raise IngestError(f"{out}: analysis tables missing or unreadable ({exc})") from None
        fs = float(summary["recording"]["series_fs_hz"])
        return cls(windows=windows, series=series, series_fs_hz=fs, psd=psd, summary=summary)

    # --- convenience ----------------------------------------------------------------------------
    @property
    def channel_names(self) -> list[str]:
        return list(self.summary["channels"])

    def to_pandas(self) -> pd.DataFrame:
        return self.windows


#: Length [s] of the enlarged window shown in the figures (the study's Fig. 1c/15a show ~10-20 s).
FOCUS_S = 20.0


def _views(windows, series, fs, summary) -> dict:
    """STFT and enlarged-window spectrum of the carbody lateral channels (cheap, recomputed on load)."""
    cfg = summary["settings"]
    names = [c for c in summary["channels"]]
    stft, focus = {}, {}
    for n in channels_of(names, body="carbody", axis="y") or names[:1]:
        x = series[n].to_numpy()
        if np.isfinite(x).sum() >= cfg["stft_window_s"] * fs:
            stft[n] = spectra.stft(x, fs, window_s=cfg["stft_window_s"], hop_s=cfg["stft_hop_s"],
                                   fmax_hz=min(10.0, 0.4 * fs))
        win = _focus_window(n, windows, summary, series["time_s"].to_numpy())
        if win is not None:
            t = series["time_s"].to_numpy()
            sel = (t >= win[0]) & (t < win[1])
            seg = x[sel]
            if len(seg) >= 4 and np.all(np.isfinite(seg)):
                focus[n] = {"start_s": win[0], "end_s": win[1], "reason": win[2],
                            "spectrum": spectra.amplitude_spectrum(seg - seg.mean(), fs)}
    return {"stft": stft, "focus": focus}


def _focus_window(name, windows, summary, t):
    """The enlarged window: centred on the strongest swaying record, else the largest-rms record."""
    eps = summary["channels"].get(name, {}).get("episodes") or []
    col = f"{name}__sway_band_power_m2ps4"
    if col not in windows or not np.isfinite(windows[col].to_numpy(dtype=float)).any():
        return None
    power = windows[col].to_numpy(dtype=float)
    mid = 0.5 * (windows["t_start_s"].to_numpy() + windows["t_end_s"].to_numpy())
    if eps:
        inside = np.zeros(len(windows), bool)
        for e in eps:
            inside |= (mid >= e["start_s"]) & (mid <= e["end_s"])
        power = np.where(inside, power, np.nan)
        reason = "strongest swaying episode"
    else:
        reason = "largest swaying-band power (no episode detected)"
    if not np.isfinite(power).any():
        return None
    c = mid[np.nanargmax(power)]
    lo = max(t[0], c - FOCUS_S / 2)
    hi = min(t[-1], lo + FOCUS_S)
    return (float(lo), float(hi), reason)


def _run_psd(series, fs, names, config):
    """Welch PSD of every channel's decimated copy (valid to 0.4 x its rate)."""
    results = {}
    info = {"segment_s": config.psd_segment_s, "fs_hz": fs}
    for n in names:
        acc = spectra.WelchAccumulator(fs, segment_s=config.psd_segment_s)
        acc.add(series[n].to_numpy())
        try:
            results[n] = acc.result()
        except AnalysisError as exc:
            info[n] = {"not_evaluated": str(exc)}
            continue
        info[n] = {"n_averages": int(results[n].n_averages), "n_skipped": int(results[n].n_skipped)}
    if not results:
        return pd.DataFrame({"freq_hz": []}), info, results
    freq = next(iter(results.values())).freq_hz
    keep = freq <= 0.4 * fs
    df = pd.DataFrame({"freq_hz": freq[keep], **{k: r.psd_m2ps4_per_hz[keep] for k, r in results.items()}})
    info["resolution_hz"] = float(freq[1] - freq[0]) if len(freq) > 1 else None
    return df, info, results


def _stats(values) -> dict:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return {"n": 0}
    return sperling.section_statistics(v)


def _channel_summary(name, windows, series, fs, psd, config, refusal) -> dict:
    c = parse_channel(name)
    out = {"body": c.body, "direction": c.direction}
    valid = windows[f"{name}__valid"].to_numpy()
    out["n_records"] = int(len(valid))
    out["n_valid_records"] = int(valid.sum())
    # dominant frequency of the whole run from the Welch PSD (finer than a 5 s record)
    if psd is not None:
        out["dominant_frequency"] = _psd_peak(psd, config.sway_band_hz, basis="whole run (Welch PSD)")
    # Sperling
    col = f"{name}__sperling"
    if col in windows:
        st = _stats(windows[col])
        st["method"] = config.sperling_method
        st["band_hz"] = list(config.sperling_band_hz or (0.5, 40.0))
        st["compliant"] = config.sperling_band_hz is None and config.sperling_method == "gbt5599"
        st["record_s"] = config.record_s
        if st.get("n"):
            st["grade_of_max"] = sperling.sperling_grade(st["max"])
        out["sperling"] = st
    elif name in refusal:
        out["sperling"] = {"n": 0, "not_evaluated": refusal[name]}
    # swaying episodes and bogie criterion from the decimated copy
    x = series[name].to_numpy()
    t = series["time_s"].to_numpy()
    if c.body == "carbody" and c.axis == "y":
        eps = _episodes(name, x, t, fs, windows, config)
        out["episodes"] = eps
        if eps:
            out["swaying_frequency"] = _episode_frequency(x, t, fs, eps, config)
        out["by_speed"] = _by_speed(name, x, t, fs, windows, config)
    if c.body == "bogie" and c.axis == "y":
        try:
            res = criteria.bogie_instability(x, fs, limit_mps2=config.bogie_limit_mps2,
                                             n_consecutive=config.bogie_n_consecutive)
            out["bogie_instability"] = {
                "exceeded": bool(res.exceeded),
                "max_consecutive": int(res.max_consecutive),
                "limit_mps2": res.limit_mps2,
                "n_consecutive": res.n_consecutive,
                "band_hz": list(res.band_hz),
                "events": [
                    {k: (float(v) + float(t[0]) if k in ("start_s", "end_s") else v)
                     for k, v in _as_dict(e).items()} for e in res.events
                ],
            }
        except AnalysisError as exc:
            out["bogie_instability"] = {"not_evaluated": str(exc)}
    return out


def _as_dict(obj) -> dict:
    if isinstance(obj, dict):
        return obj
    return {k: (v.item() if isinstance(v, np.generic) else v) for k, v in obj.__dict__.items()}


def _psd_peak(psd, band, basis) -> dict:
    """Dominant frequency of a PSD as a summary dict."""
    try:
        d = dominant.dominant_frequency_psd(psd, band_hz=band)
    except AnalysisError as exc:
        return {"freq_hz": None, "basis": basis, "reason": str(exc)}
    return {
        "freq_hz": d.freq_hz,
        "amplitude_mps2": d.amplitude_mps2,
        "prominence": d.prominence,
        "is_clear": bool(d.is_clear),
        "resolution_hz": d.resolution_hz,
        "band_hz": list(band),
        "basis": basis,
    }


def _episodes(name, x, t, fs, windows, config) -> list[dict]:
    kw = {"band_hz": config.sway_band_hz, "min_duration_s": config.episode_min_duration_s}
    if config.episode_threshold_mps2 is not None:
        kw["threshold_mps2"] = config.episode_threshold_mps2
    found = episodes.swaying_episodes(x, fs, **kw)
    out = []
    sp = windows.get(f"{name}__sperling")
    for e in found:
        start, end = float(e.start_s) + t[0], float(e.end_s) + t[0]
        inside = (windows["t_end_s"] > start) & (windows["t_start_s"] < end)
        d = {
            "start_s": start,
            "end_s": end,
            "duration_s": end - start,
            "dominant_freq_hz": float(e.dominant_freq_hz),
            "peak_mps2": float(e.peak_mps2),
            "rms_mps2": float(e.rms_mps2),
        }
        for key in ("latitude_deg", "longitude_deg", "speed_mps"):
            if key in windows:
                v = windows.loc[inside, key].to_numpy(dtype=float)
                v = v[np.isfinite(v)]
                d[f"{key}_min"] = float(v.min()) if len(v) else None
                d[f"{key}_max"] = float(v.max()) if len(v) else None
        if sp is not None:
            v = sp[inside].to_numpy(dtype=float)
            v = v[np.isfinite(v)]
            d["peak_sperling"] = float(v.max()) if len(v) else None
        out.append(d)
    return out


def _episode_frequency(x, t, fs, eps, config) -> dict:
    """Welch PSD over the swaying episodes only: the swaying frequency."""
    acc = spectra.WelchAccumulator(fs, segment_s=config.psd_segment_s)
    for e in eps:
        sel = (t >= e["start_s"]) & (t < e["end_s"])
        if sel.sum() >= config.psd_segment_s * fs:
            acc.add(x[sel])
            acc.add(np.full(int(config.psd_segment_s * fs), np.nan))  # do not join episodes
    try:
        res = acc.result()
    except AnalysisError:
        return {"freq_hz": float(np.median([e["dominant_freq_hz"] for e in eps])),
                "basis": "median of episode frequencies (episodes shorter than one PSD segment)"}
    return _psd_peak(res, config.sway_band_hz, basis="swaying episodes (Welch PSD)")


#: Width [km/h] of the speed bins of the per-speed summary (the study's Fig. 16 practice, 10 km/h).
SPEED_BIN_KMH = 10.0


def _by_speed(name, x, t, fs, windows, config) -> list[dict]:
    """Per 10 km/h speed bin: records, Sperling, and the dominant frequency of the bin's Welch PSD.

    The hunting/swaying frequency against speed is the first thing an engineer checks: a
    kinematic (hunting) frequency grows with speed, a carbody mode stays put.  The PSD uses the
    decimated series inside the bin's valid records only (segments never span two records that
    are not adjacent), so bins need at least one PSD segment (20 s) of contiguous records.
    """
    v = windows["speed_mps"].to_numpy(dtype=float) * 3.6
    if not np.isfinite(v).any():
        return []
    valid = windows[f"{name}__valid"].to_numpy() & np.isfinite(v)
    edges = np.floor(v / SPEED_BIN_KMH)
    sp = windows.get(f"{name}__sperling")
    out = []
    seg_n = int(round(config.psd_segment_s * fs))
    for b in np.unique(edges[valid]):
        sel = valid & (edges == b)
        row = {"speed_kmh_low": float(b * SPEED_BIN_KMH), "speed_kmh_high": float((b + 1) * SPEED_BIN_KMH),
               "n_records": int(sel.sum())}
        if sp is not None:
            w = sp.to_numpy(dtype=float)[sel]
            w = w[np.isfinite(w)]
            if len(w):
                row["sperling_median"] = float(np.median(w))
                row["sperling_p95"] = float(np.percentile(w, 95))
        acc = spectra.WelchAccumulator(fs, segment_s=config.psd_segment_s)
        starts = windows["t_start_s"].to_numpy()[sel]
        # join runs of adjacent records; separate runs by a NaN gap so no segment spans two runs
        runs = np.split(starts, np.flatnonzero(np.diff(starts) > config.record_s * 1.5) + 1)
        for r in runs:
            m = (t >= r[0]) & (t < r[-1] + config.record_s)
            if m.sum() >= seg_n:
                acc.add(x[m])
                acc.add(np.full(seg_n, np.nan))
        try:
            res = acc.result()
        except AnalysisError:
            out.append(row)
            continue
        d = _psd_peak(res, config.sway_band_hz, basis="records in this speed bin (Welch PSD)")
        row.update({"dominant_freq_hz": d.get("freq_hz"), "prominence": d.get("prominence"),
                    "is_clear": d.get("is_clear"), "n_averages": int(res.n_averages)})
        out.append(row)
    return out


def _recording_summary(rec, first, windows, series_fs) -> dict:
    md = dict(rec.metadata)
    gps = rec.gps
    out = {
        "source": md.pop("source", None),
        "metadata": md,
        "fs_hz": rec.fs_hz,
        "series_fs_hz": series_fs,
        "duration_s": float(windows["t_end_s"].iloc[-1] - windows["t_start_s"].iloc[0]),
        "start_time_utc": None if first.start_time_utc is None else first.start_time_utc.isoformat(),
        "channels": rec.channel_names,
        "n_records": int(len(windows)),
        "gps": None,
    }
    if gps is not None:
        sp = windows["speed_mps"].to_numpy(dtype=float)
        lat = windows["latitude_deg"].to_numpy(dtype=float)
        out["gps"] = {
            "source": gps.source,
            "n_fixes": int(len(gps)),
            "n_valid_fixes": int(np.sum(np.asarray(gps.fix_quality) > 0)),
            "records_with_position": int(np.isfinite(lat).sum()),
            "speed_max_mps": float(np.nanmax(sp)) if np.isfinite(sp).any() else None,
            "latitude_range_deg": [float(np.nanmin(lat)), float(np.nanmax(lat))] if np.isfinite(lat).any() else None,
        }
    return out


def _swaying_summary(channels: dict, windows: pd.DataFrame) -> dict:
    eps = [e for c in channels.values() for e in c.get("episodes", [])]
    out = {"detected": bool(eps), "n_episodes": len(eps),
           "total_duration_s": float(sum(e["duration_s"] for e in eps))}
    if eps:
        freqs = [c["swaying_frequency"]["freq_hz"] for c in channels.values()
                 if c.get("swaying_frequency", {}).get("freq_hz") is not None]
        out["frequency_hz"] = float(np.median(freqs)) if freqs else None
        for key in ("speed_mps", "latitude_deg"):
            lo = [e.get(f"{key}_min") for e in eps if e.get(f"{key}_min") is not None]
            hi = [e.get(f"{key}_max") for e in eps if e.get(f"{key}_max") is not None]
            out[f"{key}_range"] = [min(lo), max(hi)] if lo else None
    return out
