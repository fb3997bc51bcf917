"""Files of a diagnosis: diagnosis.json, the improved vehicle file, and the tables the report draws.

Written by :func:`write_diagnosis` into an output folder (docs/diagnose.md):

* ``diagnosis.json`` - schema ``carsway.diagnose/1`` (:meth:`Diagnosis.to_dict`);
* ``vehicle-diagnosed.toml`` - the improved vehicle (``carsway simulate`` runs it);
* ``spectra.parquet`` - PSD per source (recording / before / after), speed bin, channel;
* ``band_levels.parquet`` - band levels with their effective number of averages;
* ``residuals.parquet`` - the residual map before and after, cell by cell;
* ``speed_features.parquet`` - dominant frequency, Sperling index and swaying-band rms per speed bin.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from carsway.diagnose.features import FeatureSet
from carsway.outputs import write_json_atomic, write_parquet_atomic, write_text_atomic

SOURCES = ("recording", "before", "after")


def _spectra(fs: FeatureSet, source: str, fmax: float = 15.0) -> pd.DataFrame:
    rows = []
    f = fs.freq_hz
    sel = (f > 0) & (f <= fmax)
    for i, b in enumerate(fs.bins):
        for j, ch in enumerate(fs.channels):
            rows.append(pd.DataFrame({"source": source, "speed_bin": b.label, "speed_kmh": b.speed_mps * 3.6,
                                      "channel": ch, "freq_hz": f[sel], "psd_m2ps4_per_hz": fs.psd[i, j][sel]}))
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()


def _bands(fs: FeatureSet, source: str) -> pd.DataFrame:
    df = fs.to_pandas()
    df.insert(0, "source", source)
    return df


def _speed_features(fs: FeatureSet, source: str) -> pd.DataFrame:
    rows = []
    for i, b in enumerate(fs.bins):
        for j, ch in enumerate(fs.channels):
            rows.append({"source": source, "speed_bin": b.label, "speed_kmh": b.speed_mps * 3.6, "channel": ch,
                         "status": b.status, "dominant_hz": fs.dominant_hz[i, j], "sperling": fs.sperling[i, j],
                         "sway_rms_mps2": fs.sway_rms[i, j]})
    return pd.DataFrame(rows)


def report_tables(diag) -> dict[str, pd.DataFrame]:
    """The tables of the report (also written to the output folder)."""
    feats = {"recording": diag.recording, **diag.overlay_features()}
    spectra, bands, speed = [], [], []
    for src, fs in feats.items():
        if fs is None:
            continue
        spectra.append(_spectra(fs, src))
        bands.append(_bands(fs, src))
        speed.append(_speed_features(fs, src))
    res = []
    for which, fr in (("before", diag.before), ("after", diag.final)):
        if fr is None:
            continue
        df = fr.residuals.to_pandas()
        df.insert(0, "which", which)
        res.append(df)
    cat = lambda parts: pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()  # noqa: E731
    return {"spectra": cat(spectra), "band_levels": cat(bands), "residuals": cat(res),
            "speed_features": cat(speed)}


def write_diagnosis(diag, out_dir: Path | str) -> dict[str, Path]:
    """Write the files of the module docstring into ``out_dir`` (which must exist)."""
    from carsway.model.param_files import vehicle_to_toml

    out = Path(out_dir)
    paths = {"diagnosis": write_json_atomic(out / "diagnosis.json", diag.to_dict())}
    if diag.improved is not None:
        paths["vehicle"] = write_text_atomic(out / "vehicle-diagnosed.toml", vehicle_to_toml(diag.improved))
    for name, df in report_tables(diag).items():
        if len(df):
            paths[name] = write_parquet_atomic(out / f"{name}.parquet", df)
    return paths


def read_tables(folder: Path | str) -> dict[str, pd.DataFrame]:
    """The report tables of an output folder (missing ones as empty frames)."""
    out = {}
    for name in ("spectra", "band_levels", "residuals", "speed_features"):
        p = Path(folder) / f"{name}.parquet"
        out[name] = pd.read_parquet(p) if p.exists() else pd.DataFrame()
    return out


def finite(x) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None
