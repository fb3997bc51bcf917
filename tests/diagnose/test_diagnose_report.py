"""The diagnosis report: figures from the saved tables, the page, re-rendering from a folder."""

import json

import numpy as np
import pandas as pd

from carsway.report.diagnose_report import plot_residual_map, plot_spectra, rerender, summary_lines


def _tables():
    f = np.geomspace(0.3, 15, 50)
    spectra = pd.concat([pd.DataFrame({"source": s, "speed_bin": b, "speed_kmh": v, "channel": "carbody_front_y",
                                       "freq_hz": f, "psd_m2ps4_per_hz": k / (1 + (f - 1) ** 2)})
                         for s, k in (("recording", 2.0), ("before", 1.0), ("after", 1.9))
                         for b, v in (("150-170 km/h", 160.0), ("190-210 km/h", 200.0))])
    rows = []
    for which, shift in (("before", 3.0), ("after", 0.1)):
        for b in ("150-170 km/h", "190-210 km/h"):
            for lo, hi in ((0.5, 0.63), (0.63, 0.8), (0.8, 1.0)):
                rows.append({"which": which, "speed_bin": b, "speed_kmh": 0.0, "channel": "carbody_front_y",
                             "band_lo_hz": lo, "band_hi_hz": hi, "r_db": shift, "sigma_db": 1.0, "z": shift,
                             "valid": True, "significant": shift > 2, "not_evaluated": ""})
    speed = pd.DataFrame([{"source": s, "speed_bin": b, "speed_kmh": v, "channel": "carbody_front_y", "status": "ok",
                           "dominant_hz": 0.9, "sperling": 2.0 + 0.1 * k, "sway_rms_mps2": 0.1}
                          for k, s in enumerate(("recording", "before", "after"))
                          for b, v in (("150-170 km/h", 160.0), ("190-210 km/h", 200.0))])
    return {"spectra": spectra, "band_levels": pd.DataFrame(), "residuals": pd.DataFrame(rows), "speed_features": speed}


def test_figures_draw_what_the_tables_hold():
    t = _tables()
    fig = plot_spectra(t, "carbody_front_y")
    assert len([a for a in fig.axes if a.lines]) == 2 and len(fig.axes[0].lines) == 3
    fig = plot_residual_map(t, "before")
    patches = [p for a in fig.axes for p in a.patches]
    assert len(patches) == 6        # every "before" cell is significant, outlined


def test_rerender_from_a_folder(tmp_path):
    t = _tables()
    for name, df in t.items():
        if len(df):
            df.to_parquet(tmp_path / f"{name}.parquet")
    d = {"schema": "carsway.diagnose/1", "outcome": "mechanism", "headline": "missing physics: yaw-damper unloading",
         "confidence": "high", "named": [{"title": "yaw-damper unloading", "description": "unloads at 3.3 mm/s",
                                          "notes": "notes §11 #1"}],
         "misfit": {"before_db": 2.0, "after_db": 0.1, "before_chi2": 400.0, "after_chi2": 150.0, "n_cells": 100,
                    "backend": "simulation"},
         "findings": ["between 190 and 210 km/h ..."], "speed_bins": [], "sensors": [], "notes": [], "oma": {}}
    (tmp_path / "diagnosis.json").write_text(json.dumps(d))
    page = rerender(tmp_path)
    html = page.read_text()
    assert "missing physics: yaw-damper unloading" in html and "unloads at 3.3 mm/s" in html
    assert (tmp_path / "residual_map_before.png").exists() and (tmp_path / "sperling_vs_speed.png").exists()
    assert summary_lines(d)[0].startswith("missing physics") and "before 2.00 dB" in summary_lines(d)[2]


def test_summary_says_why_within_noise_can_have_a_misfit():
    """"Nothing is missing" beside a misfit above 0 dB reads as a contradiction unless the summary says that
    the noise test allows the model-form tolerance (verdict.within_noise) and the misfit measure does not."""
    d = {"outcome": "nothing_missing", "headline": "nothing is missing: the baseline fits the recording within noise",
         "confidence": "high", "named": [], "notes": [],
         "misfit": {"before_db": 1.66, "after_db": 1.66, "backend": "simulation", "model_form_floor_db": 1.0}}
    line = next(s for s in summary_lines(d) if s.startswith("misfit"))
    assert line.startswith("misfit beyond estimation noise (log-spectral distance): before 1.66 dB")
    assert "allows a 1 dB model-form tolerance" in line
    fits = {**d, "misfit": {**d["misfit"], "before_db": 0.0, "after_db": 0.0}}
    assert "tolerance" not in next(s for s in summary_lines(fits) if s.startswith("misfit"))
    named = {**d, "outcome": "mechanism", "headline": "missing physics: conicity"}
    assert "tolerance" not in next(s for s in summary_lines(named) if s.startswith("misfit"))
    # a name withdrawn by rule 12: the misfit is the file's values', the fitting re-tune a second-track grid point
    withdrawn = {**d, "verdict": {"reasons": ["best single candidate conicity: ...", "withdrawn: conicity was named"]}}
    line = next(s for s in summary_lines(withdrawn) if s.startswith("misfit"))
    assert "tolerance" not in line and line.endswith("fits within noise on a second track")
    # since stop 23 the simulation stage simulates that re-tune as the model after (refine._retune_final)
    from carsway.diagnose.refine import RETUNE_FINAL

    after = {**withdrawn, "final": {"message": f"{RETUNE_FINAL}creep.reduction +1 stated uncertainties, simulated"}}
    line = next(s for s in summary_lines(after) if s.startswith("misfit"))
    assert line.endswith("after: the re-tune in the headline") and "second track" not in line
