"""Figures and the HTML report of a diagnosis (``carsway diagnose``, ``carsway report``).

Before/after overlays of the recording against the baseline ("before") and
the diagnosed model ("after"): PSD per speed bin, dominant frequency against
speed, Sperling index against speed, and the residual maps with their
significant cells; the misfit numbers and the candidate ranking.  Every
``plot_*`` takes the saved tables of :mod:`carsway.diagnose.output`, so the
report can be re-rendered from a folder without recomputation (:func:`rerender`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from carsway.report.html import SPERLING_LIMIT, Section, figure_png, fmt, new_figure, write_report

STYLE = {"recording": dict(color="0.1", lw=1.3, label="recording"),
         "before": dict(color="tab:red", lw=1.0, ls="--", label="model before"),
         "after": dict(color="tab:blue", lw=1.0, label="model after")}


def _channels(tables) -> list[str]:
    sp = tables["spectra"]
    return list(dict.fromkeys(sp["channel"])) if len(sp) else []


def plot_spectra(tables: dict, channel: str, max_bins: int = 6):
    """PSD per speed bin for one channel: recording, model before, model after."""
    sp = tables["spectra"]
    sp = sp[sp["channel"] == channel]
    bins = list(dict.fromkeys(sp["speed_bin"]))[-max_bins:]
    ncol = min(3, max(1, len(bins)))
    nrow = max(1, int(np.ceil(len(bins) / ncol)))
    fig, axes = new_figure(11, 2.9 * nrow, nrow, ncol, squeeze=False, sharex=True)
    for k, b in enumerate(bins):
        ax = axes[k // ncol][k % ncol]
        drawn = set()
        for src, style in STYLE.items():
            d = sp[(sp["speed_bin"] == b) & (sp["source"] == src)]
            if d["psd_m2ps4_per_hz"].notna().any():
                ax.loglog(d["freq_hz"], d["psd_m2ps4_per_hz"], **style)
                drawn.add(src)
        if drawn == {"recording"}:
            ax.text(0.97, 0.95, "not diagnosed (see the speed bins table)", transform=ax.transAxes,
                    ha="right", va="top", fontsize=8, color="0.3",
                    bbox={"facecolor": "white", "edgecolor": "0.8", "boxstyle": "round,pad=0.3"})
        ax.set_title(f"{channel}, {b}", fontsize=9)
        ax.grid(True, which="both", alpha=0.25)
        ax.set_xlim(0.2, 15)
        if k % ncol == 0:
            ax.set_ylabel("PSD [(m/s²)²/Hz]")
        if k // ncol == nrow - 1:
            ax.set_xlabel("frequency [Hz]")
    for k in range(len(bins), nrow * ncol):
        axes[k // ncol][k % ncol].set_axis_off()
    if bins:
        axes[0][0].legend(fontsize=7, loc="lower left")
    return fig


def _speed_plot(tables: dict, column: str, ylabel: str, limit=None):
    sf = tables["speed_features"]
    chans = [c for c in dict.fromkeys(sf["channel"])] if len(sf) else []
    if column == "sperling":
        chans = [c for c in chans if sf[(sf["channel"] == c)][column].notna().any()]
    fig, axes = new_figure(10, 3.2 * max(1, len(chans)), max(1, len(chans)), 1, squeeze=False, sharex=True)
    for i, ch in enumerate(chans):
        ax = axes[i][0]
        for src, style in STYLE.items():
            d = sf[(sf["channel"] == ch) & (sf["source"] == src)].sort_values("speed_kmh")
            if len(d):
                ax.plot(d["speed_kmh"], d[column], marker="o", ms=4, **style)
        if limit is not None:
            ax.axhline(limit, color="tab:orange", lw=0.8, ls=":", label=f"limit {limit:g}")
        ax.set_ylabel(f"{ch}\n{ylabel}")
        ax.grid(True, alpha=0.3)
    if chans:
        axes[-1][0].set_xlabel("speed [km/h]")
        axes[0][0].legend(fontsize=8)
    return fig


def plot_dominant_frequency(tables: dict):
    """Dominant frequency in the swaying band against speed."""
    return _speed_plot(tables, "dominant_hz", "dominant frequency [Hz]")


def plot_sperling(tables: dict):
    """Band-limited Sperling index (GB/T 5599 method, 0.5-20 Hz) against speed."""
    return _speed_plot(tables, "sperling", "Sperling W (0.5-20 Hz)", limit=SPERLING_LIMIT)


def plot_residual_map(tables: dict, which: str):
    """Residual r [dB] over speed bin x band per channel; significant cells outlined."""
    rs = tables["residuals"]
    rs = rs[rs["which"] == which] if len(rs) else rs
    chans = list(dict.fromkeys(rs["channel"])) if len(rs) else []
    ncol = min(2, max(1, len(chans)))
    nrow = max(1, int(np.ceil(len(chans) / ncol)))
    fig, axes = new_figure(11, 3.0 * nrow, nrow, ncol, squeeze=False)
    im = None
    for k, ch in enumerate(chans):
        ax = axes[k // ncol][k % ncol]
        d = rs[rs["channel"] == ch]
        bins = list(dict.fromkeys(d["speed_bin"]))
        lo = np.sort(d["band_lo_hz"].unique())
        hi = np.sort(d["band_hi_hz"].unique())
        edges = np.concatenate([lo, hi[-1:]])
        grid = np.full((len(bins), len(lo)), np.nan)
        sig = np.zeros_like(grid, dtype=bool)
        for _, row in d.iterrows():
            i = bins.index(row["speed_bin"])
            j = int(np.searchsorted(lo, row["band_lo_hz"]))
            grid[i, j] = row["r_db"] if row["valid"] else np.nan
            sig[i, j] = bool(row["significant"])
        im = ax.pcolormesh(edges, np.arange(len(bins) + 1), grid, cmap="RdBu_r", vmin=-12, vmax=12)
        for i, j in zip(*np.nonzero(sig)):
            ax.add_patch(_rect(edges[j], i, edges[j + 1] - edges[j]))
        ax.set_xscale("log")
        ax.set_yticks(np.arange(len(bins)) + 0.5)
        ax.set_yticklabels(bins, fontsize=7)
        ax.set_title(f"{ch}: recording / model {which} [dB]", fontsize=9)
        ax.set_xlabel("frequency [Hz]")
    for k in range(len(chans), nrow * ncol):
        axes[k // ncol][k % ncol].set_axis_off()
    if im is not None:
        fig.colorbar(im, ax=axes, shrink=0.8, label="residual [dB]")
    return fig


def _rect(x0, y0, w):
    from matplotlib.patches import Rectangle

    return Rectangle((x0, y0), w, 1, fill=False, ec="k", lw=1.0)


def _ranking_rows(d: dict) -> list[list]:
    rows = []
    entries = [("baseline (track fitted)", d.get("baseline")), ("re-tuned baseline", d.get("retuned"))]
    entries += [(c["structure"], c) for c in d.get("candidates", []) if c]
    entries += [(p["structure"], p) for p in d.get("pairs", []) if p]
    entries += [(f"{p['structure']} (simulated)", p) for p in d.get("simulated", []) if p]
    if d.get("before") and d["before"].get("backend") == "simulation":
        entries.insert(0, ("baseline (simulated)", d["before"]))
    best = min((e["bic"] for _, e in entries if e and e.get("bic") is not None), default=0.0)
    for name, e in entries:
        if not e:
            continue
        rows.append([name, e.get("backend"), e.get("chi2"), e.get("n_cells"), e.get("n_params"), e.get("bic"),
                     None if e.get("bic") is None else e["bic"] - best, e.get("cv_chi2_per_cell"), e.get("lsd_db")])
    return rows


#: The line of a parameter the re-tune moved without removing the residual (verdict rule 15).
MOVED = "moved by the re-tune, which does not remove the residual (so not called mis-set): "


def build_sections(d: dict, tables: dict) -> list[Section]:
    head = Section("Verdict")
    head.text(d["headline"] + (f" (confidence: {d['confidence']})" if d.get("confidence") not in (None, "n/a") else ""))
    for n in d.get("named", []):
        head.text(f"{n['title']}: {n['description']} ({n.get('notes', '')})")
    for m in d.get("mis_set", []):
        head.text(f"mis-set: {m['parameter']} {m['file_value']:.4g} -> {m['fitted_value']:.4g} "
                  f"({m['change'] * 100:+.0f} %, stated uncertainty ±{m['stated_uncertainty'] * 100:.0f} %)")
    for m in d.get("moved", []):
        head.text(f"{MOVED}{m['parameter']} {m['file_value']:.4g} -> {m['fitted_value']:.4g} "
                  f"({m['change'] * 100:+.0f} %, stated uncertainty ±{m['stated_uncertainty'] * 100:.0f} %)")
    if d.get("notes"):
        head.bullets(d["notes"])
    where = Section("Where the recording and the model differ")
    where.bullets(d.get("findings") or ["no finding"])
    mis = d.get("misfit") or {}
    fig = Section("Before and after")
    fig.table(["", "log-spectral distance [dB]", "chi²", "cells", "model"],
              [["before (baseline, track fitted)", mis.get("before_db"), mis.get("before_chi2"), mis.get("n_cells"),
                mis.get("backend")],
               ["after (diagnosed model)", mis.get("after_db"), mis.get("after_chi2"), mis.get("n_cells"),
                mis.get("backend")]],
              caption="log-spectral distance sqrt(mean r²) over the evaluated residual-map cells (notes §10.2)")
    rows = (d.get("sperling") or {}).get("rows") or []
    if rows:
        fig.table(["speed bin", "channel", "recording", "before", "after", "after - recording"],
                  [[r["speed_bin"], r["channel"], r["recording"], r["before"], r["after"],
                    r["after"] - r["recording"]] for r in rows],
                  caption=f"carbody lateral Sperling index (band-limited, 0.5-20 Hz); {_models_from(d['sperling'])}"
                          f" (the misfit above from the decision's own simulation)")
    for ch in _channels(tables):
        fig.figure(f"spectra_{ch}", figure_png(plot_spectra(tables, ch)),
                   f"{ch}: PSD per speed bin, recording and model before/after")
    if len(tables["speed_features"]):
        fig.figure("dominant_frequency", figure_png(plot_dominant_frequency(tables)),
                   "dominant frequency in the swaying band against speed")
        if tables["speed_features"]["sperling"].notna().any():
            fig.figure("sperling_vs_speed", figure_png(plot_sperling(tables)),
                       "band-limited Sperling index (GB/T 5599 spectral sum, 0.5-20 Hz; not compliant) against speed"
                       + (f"; {_models_from(d['sperling'])}" if d.get("sperling") else ""))
    if len(tables["residuals"]):
        for which in ("before", "after"):
            if (tables["residuals"]["which"] == which).any():
                fig.figure(f"residual_map_{which}", figure_png(plot_residual_map(tables, which)),
                           f"residual map, model {which}: outlined cells are significant against the estimation noise")
    rank = Section("Candidates")
    rank.table(["structure", "model", "chi²", "cells", "params", "BIC", "ΔBIC", "held-out chi²/cell", "LSD [dB]"],
               _ranking_rows(d), caption="BIC = chi² + k ln n; held-out: two folds over speed bins")
    for r in (d.get("verdict") or {}).get("reasons", []):
        rank.text(r)
    oma = Section("Operational modal analysis of the swaying")
    rows = []
    for label, e in (d.get("oma") or {}).items():
        meas = ", ".join(f"{m['freq_hz']:.2f} Hz / {100 * m['damping_ratio']:.1f} %" for m in e.get("modes", [])[:3])
        mod = ", ".join(f"{m['freq_hz']:.2f} Hz / {100 * m['damping_ratio']:.1f} %" for m in e.get("model", []))
        rd = (e.get("random_decrement") or {}).get("table") or {}
        trend = ""
        if rd.get("damping_ratio"):
            zs = [z for z in rd["damping_ratio"] if z is not None and z == z]
            lv = [a for a, z in zip(rd["level_mps2"], rd["damping_ratio"]) if z is not None and z == z]
            if len(zs) >= 2:
                trend = f"{100 * zs[0]:.1f} % at {lv[0]:.3f} m/s² -> {100 * zs[-1]:.1f} % at {lv[-1]:.3f} m/s²"
        rows.append([label, meas or "none stable", mod, trend])
    if rows:
        oma.table(["speed bin", "measured modes (SSI-COV): f / damping", "baseline model, least damped",
                   "random decrement damping vs trigger level"], rows,
                  caption="SSI-COV on the carbody lateral channels (Peeters & De Roeck 1999); random decrement "
                          "with Hilbert envelope on the least-damped measured mode (notes §10.6-10.7)")
    else:
        oma.text("no stable mode identified")
    bins = Section("Speed bins and channels")
    bins.table(["speed bin", "mean speed [km/h]", "windows", "duration [s]", "status"],
               [[f"{b['lo_kmh']:.0f}-{b['hi_kmh']:.0f} km/h", b["speed_kmh"], b["n_windows"], b["duration_s"],
                 b["status"] if not b.get("message") else b["message"]] for b in d.get("speed_bins", [])])
    bins.table(["channel", "body", "x [m]", "y [m]", "z [m]", "position from"],
               [[s["channel"], s["body"], s["x_m"], s["y_m"], s["z_m"], s["source"]] for s in d.get("sensors", [])])
    return [head, where, fig, rank, oma, bins]


def write_diagnosis_report(d: dict, tables: dict, out_dir) -> Path:
    """Figures and ``report.html`` of a diagnosis (``d`` is diagnosis.json as a dict)."""
    veh = d.get("vehicle", {})
    sub = f"carsway {d.get('carsway_version', '')} - vehicle {veh.get('name', '')} - outcome {d.get('outcome')}"
    return write_report(out_dir, "report.html", "carsway diagnose", sub, build_sections(d, tables))


def rerender(folder) -> Path:
    """Re-render the report of a diagnosis output folder from its saved files (``carsway report``)."""
    from carsway.diagnose.output import read_tables
    from carsway.errors import IngestError

    folder = Path(folder)
    try:
        d = json.loads((folder / "diagnosis.json").read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise IngestError(f"{folder}: no diagnosis.json; is this a carsway diagnose output folder?") from None
    return write_diagnosis_report(d, read_tables(folder), folder)


def sperling_line(d: dict) -> str | None:
    """One line: the largest carbody Sperling difference model - recording, before and after."""
    sp = d.get("sperling") or {}
    parts = []
    for k in ("before", "after"):
        r = sp.get(f"largest_{k}")
        if r:
            parts.append(f"{k} {r['difference']:+.2f} ({r['channel']}, {r['speed_kmh']:.0f} km/h)")
    if not parts:
        return None
    return (f"Sperling, carbody lateral ({_models_from(sp)}): largest model - recording {', '.join(parts)}")


def _models_from(sp: dict) -> str:
    return (f"models simulated {sp['segment_s']:g} s per speed bin" if sp.get("segment_s")
            else "models from the spectral model")


def summary_lines(d: dict) -> list[str]:
    """The text summary the command prints."""
    out = [d["headline"] + (f" (confidence {d['confidence']})" if d.get("confidence") not in (None, "n/a") else "")]
    for n in d.get("named", []):
        out.append(f"  {n['description']}")
    for m in d.get("mis_set", []):
        out.append(f"  mis-set: {m['parameter']} {m['file_value']:.4g} -> {m['fitted_value']:.4g}")
    for m in d.get("moved", []):
        out.append(f"  {MOVED}{m['parameter']} {m['file_value']:.4g} -> {m['fitted_value']:.4g}")
    mis = d.get("misfit") or {}
    if mis.get("before_db") is not None:
        line = (f"misfit beyond estimation noise (log-spectral distance): before {fmt(mis['before_db'])} dB, after "
                f"{fmt(mis.get('after_db'))} dB ({mis.get('backend')})")
        from carsway.diagnose.refine import RETUNE_FINAL
        from carsway.diagnose.verdict import simulated_retune, withdrawn

        why = (d.get("verdict") or {}).get("reasons", [])
        if str((d.get("final") or {}).get("message", "")).startswith(RETUNE_FINAL):
            # rules 12, 13: the model after is the re-tune in the headline (refine._retune_final)
            line += "; after: the re-tune in the headline"
        elif d.get("outcome") == "nothing_missing" and (withdrawn(why) or simulated_retune(why)):
            # a diagnosis re-decided from stored fits (twin_suite --rescore): the re-tune was not simulated
            line += "; the file's values - the re-tune in the headline fits within noise on a second track"
        elif d.get("outcome") == "nothing_missing" and (mis.get("after_db") or 0.0) > 0.0 and mis.get("model_form_floor_db"):
            # the verdict's noise test allows the model-form tolerance, the misfit measure does not
            line += (f"; within noise all the same: the noise test allows a {mis['model_form_floor_db']:g} dB "
                     "model-form tolerance per cell, this measure does not")
        out.append(line)
    sp = sperling_line(d)
    if sp:
        out.append(sp)
    for s in (d.get("findings") or [])[:4]:
        out.append(f"finding: {s}")
    for n in d.get("notes", []):
        out.append(f"note: {n}")
    return out
