"""Figures and the HTML report of one analysed run (``carsway analyze``, ``carsway report``).

The figures follow the carbody-swaying study's Fig. 1: STFT (1a), lateral
Sperling index along the run with the 2.5 limit (1b), the time history with
an enlarged window (1c) and the spectrum with the dominant frequency (1d);
plus Sperling against speed and where along the line the vehicle swayed.
Every ``plot_*`` takes an :class:`~carsway.analysis.AnalysisResult` and draws
what it holds; nothing is recomputed here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from carsway.analysis.result import AnalysisResult
from carsway.channels import channels_of
from carsway.report.html import SPERLING_LIMIT, Section, envelope, figure_png, new_figure, write_report

KMH = 3.6


def _episodes(result: AnalysisResult, name: str) -> list[dict]:
    return result.summary["channels"].get(name, {}).get("episodes") or []


def _shade(ax, eps, color="tab:red", label="swaying episode"):
    for i, e in enumerate(eps):
        ax.axvspan(e["start_s"], e["end_s"], color=color, alpha=0.12, lw=0, label=label if i == 0 else None)


def plot_time_history(result: AnalysisResult, name: str):
    """Lateral (or any) acceleration over the whole run and in the enlarged window."""
    fig, (a1, a2) = new_figure(10, 5.6, 2, 1)
    s = result.series
    t = s["time_s"].to_numpy()
    a1.plot(*envelope(t, s[name].to_numpy()), lw=0.4, color="0.15")  # min/max per pixel column
    _shade(a1, _episodes(result, name))
    a1.set_xlabel("time [s]")
    a1.set_ylabel(f"{name} [m/s²]")
    a1.set_title(f"{name}: whole run (decimated to {result.series_fs_hz:.0f} Hz)")
    if _episodes(result, name):
        a1.legend(loc="upper right", fontsize=8)
    foc = result.focus.get(name)
    if foc:
        sel = (t >= foc["start_s"]) & (t < foc["end_s"])
        a2.plot(t[sel], s[name].to_numpy()[sel], lw=0.9, color="0.1")
        a1.axvspan(foc["start_s"], foc["end_s"], color="tab:blue", alpha=0.15, lw=0)
        sp = s["speed_mps"].to_numpy()[sel] if "speed_mps" in s else np.array([np.nan])
        lat = s["latitude_deg"].to_numpy()[sel] if "latitude_deg" in s else np.array([np.nan])
        where = []
        if np.isfinite(sp).any():
            where.append(f"{np.nanmean(sp) * KMH:.0f} km/h")
        if np.isfinite(lat).any():
            where.append(f"latitude {np.nanmean(lat):.4f}°")
        a2.set_title(f"enlarged: {foc['reason']}" + (f" ({', '.join(where)})" if where else ""))
        a2.set_xlabel("time [s]")
        a2.set_ylabel(f"{name} [m/s²]")
    else:
        a2.set_axis_off()
    return fig


def plot_spectrum(result: AnalysisResult, name: str):
    """Whole-run PSD and the enlarged window's amplitude spectrum, dominant frequency marked."""
    fig, (a1, a2) = new_figure(10, 5.6, 2, 1)
    psd = result.psd
    ch = result.summary["channels"].get(name, {})
    band = result.summary["settings"]["sway_band_hz"]
    if name in psd:
        f = psd["freq_hz"].to_numpy()
        p = psd[name].to_numpy()
        sel = (f > 0) & (f <= 10)
        a1.semilogy(f[sel], p[sel], lw=1.0, color="0.15")
        a1.axvspan(band[0], band[1], color="tab:orange", alpha=0.08, lw=0, label="swaying band")
        dom = ch.get("dominant_frequency") or {}
        if dom.get("freq_hz"):
            a1.axvline(dom["freq_hz"], color="tab:red", ls="--", lw=1,
                       label=f"dominant {dom['freq_hz']:.3f} Hz ({'clear' if dom.get('is_clear') else 'not clear'})")
        sw = ch.get("swaying_frequency") or {}
        if sw.get("freq_hz"):
            a1.axvline(sw["freq_hz"], color="tab:purple", ls=":", lw=1.2,
                       label=f"in swaying episodes {sw['freq_hz']:.3f} Hz")
        a1.set_xlabel("frequency [Hz]")
        a1.set_ylabel("PSD [(m/s²)²/Hz]")
        a1.set_title(f"{name}: Welch PSD of the run ({result.summary['psd'].get('segment_s')} s segments)")
        a1.legend(fontsize=8, loc="upper right")
    foc = result.focus.get(name)
    if foc:
        spec = foc["spectrum"]
        f = np.asarray(spec.freq_hz)
        amp = np.asarray(spec.amplitude_mps2)
        sel = (f > 0) & (f <= 10)
        a2.plot(f[sel], amp[sel], lw=1.0, color="0.15")
        inband = sel & (f >= band[0]) & (f <= band[1])
        if inband.any():
            k = np.flatnonzero(inband)[np.argmax(amp[inband])]
            a2.plot(f[k], amp[k], "v", color="tab:red", ms=8, label=f"peak {f[k]:.2f} Hz, {amp[k]:.3f} m/s²")
            a2.legend(fontsize=8)
        a2.set_xlabel("frequency [Hz]")
        a2.set_ylabel("amplitude [m/s²]")
        a2.set_title(f"amplitude spectrum of the enlarged window ({foc['end_s'] - foc['start_s']:.0f} s)")
    else:
        a2.set_axis_off()
    return fig


def plot_stft(result: AnalysisResult, name: str):
    """STFT amplitude, 0-5 Hz, against time (the study's Fig. 1a / 15e-f)."""
    fig, ax = new_figure(10, 4.0)
    st = result.stft.get(name)
    if st is None:
        ax.text(0.5, 0.5, "STFT not available (log shorter than one STFT window)", ha="center",
                transform=ax.transAxes)
        return fig
    f = np.asarray(st.freq_hz)
    sel = f <= 5.0
    amp = np.asarray(st.amplitude_mps2)[sel]
    finite = amp[np.isfinite(amp)]
    vmax = float(np.percentile(finite, 99.5)) if finite.size else 1.0
    mesh = ax.pcolormesh(np.asarray(st.time_s) + result.series["time_s"].iloc[0], f[sel], amp,
                         shading="nearest", cmap="viridis", vmin=0, vmax=vmax)
    fig.colorbar(mesh, ax=ax, label="amplitude [m/s²]")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("frequency [Hz]")
    cfg = result.summary["settings"]
    ax.set_title(f"{name}: STFT ({cfg['stft_window_s']:g} s window, {cfg['stft_hop_s']:g} s hop)")
    return fig


def _sperling_cols(result):
    cols = [c[: -len("__sperling")] for c in result.windows.columns if c.endswith("__sperling")]
    lat = [c for c in cols if c.endswith("_y")]
    ver = [c for c in cols if c.endswith("_z")]
    return lat, ver


def plot_sperling_along(result: AnalysisResult):
    """Lateral and vertical Sperling per record along the run, with the 2.5 limit (Fig. 1b)."""
    w = result.windows
    has_lat = "latitude_deg" in w and np.isfinite(w["latitude_deg"].to_numpy(dtype=float)).any()
    fig, axes = new_figure(10, 6.4 if has_lat else 3.6, 2 if has_lat else 1, 1, squeeze=False)
    lat_ch, ver_ch = _sperling_cols(result)
    mid = 0.5 * (w["t_start_s"] + w["t_end_s"])
    ax = axes[0][0]
    for n in lat_ch:
        ax.plot(mid, w[f"{n}__sperling"], ".-", ms=2.5, lw=0.6, label=f"lateral {n}")
    for n in ver_ch:
        ax.plot(mid, w[f"{n}__sperling"], ".-", ms=2.5, lw=0.6, alpha=0.7, label=f"vertical {n}")
    for n in lat_ch:
        _shade(ax, _episodes(result, n))
    ax.axhline(SPERLING_LIMIT, color="tab:red", ls="--", lw=1, label="limit 2.5")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("Sperling index W")
    ax.set_title("Sperling index per 5 s record (GB/T 5599-2019)")
    ax.legend(fontsize=8, ncols=3, loc="upper left")
    if has_lat:
        ax = axes[1][0]
        for n in lat_ch:
            ax.plot(w["latitude_deg"], w[f"{n}__sperling"], ".", ms=3, label=f"lateral {n}")
        ax.axhline(SPERLING_LIMIT, color="tab:red", ls="--", lw=1)
        ax.set_xlabel("latitude [°]")
        ax.set_ylabel("lateral Sperling W")
        ax.set_title("lateral Sperling index along the line")
    return fig


def plot_sperling_vs_speed(result: AnalysisResult):
    """Sperling index of every record against speed (the study's Fig. 16 for one run)."""
    fig, ax = new_figure(8, 4.4)
    w = result.windows
    lat_ch, ver_ch = _sperling_cols(result)
    v = w["speed_mps"].to_numpy(dtype=float) * KMH
    if not np.isfinite(v).any():
        ax.text(0.5, 0.5, "no GPS speed: Sperling against speed not available", ha="center",
                transform=ax.transAxes)
        return fig
    for n in lat_ch:
        ax.plot(v, w[f"{n}__sperling"], "o", ms=3, alpha=0.6, label=f"lateral {n}")
    for n in ver_ch:
        ax.plot(v, w[f"{n}__sperling"], "s", ms=2.5, alpha=0.4, label=f"vertical {n}")
    ax.axhline(SPERLING_LIMIT, color="tab:red", ls="--", lw=1, label="limit 2.5")
    ax.set_xlabel("speed [km/h]")
    ax.set_ylabel("Sperling index W")
    ax.set_title("Sperling index against speed")
    ax.legend(fontsize=8)
    return fig


def plot_where(result: AnalysisResult):
    """Speed and swaying-band amplitude along the line: where the vehicle swayed."""
    w = result.windows
    fig, (a1, a2) = new_figure(10, 5.6, 2, 1, sharex=True)
    lat = w["latitude_deg"].to_numpy(dtype=float)
    use_lat = np.isfinite(lat).any()
    x = lat if use_lat else 0.5 * (w["t_start_s"] + w["t_end_s"]).to_numpy()
    xlabel = "latitude [°]" if use_lat else "time [s]"
    a1.plot(x, w["speed_mps"].to_numpy(dtype=float) * KMH, ".", ms=2.5, color="0.3")
    a1.set_ylabel("speed [km/h]")
    a1.set_title("where along the line the vehicle swayed")
    for n in channels_of(result.channel_names, body="carbody", axis="y"):
        amp = np.sqrt(2 * w[f"{n}__sway_band_power_m2ps4"].to_numpy(dtype=float))
        a2.plot(x, amp, ".", ms=3, label=f"{n}: swaying-band amplitude")
        for e in _episodes(result, n):
            inside = (w["t_end_s"] > e["start_s"]) & (w["t_start_s"] < e["end_s"])
            a1.plot(x[inside.to_numpy()], (w["speed_mps"] * KMH)[inside], ".", ms=4, color="tab:red")
            a2.plot(x[inside.to_numpy()], amp[inside.to_numpy()], ".", ms=4, color="tab:red")
    a2.set_ylabel("band amplitude √2·rms [m/s²]")
    a2.set_xlabel(xlabel)
    a2.legend(fontsize=8, loc="upper left")
    a1.plot([], [], ".", color="tab:red", label="in a swaying episode")
    a1.legend(fontsize=8, loc="upper left")
    return fig


# --- the page -------------------------------------------------------------------------------

def findings_text(result: AnalysisResult) -> list[str]:
    """Plain-language key findings (also printed by the CLI)."""
    s = result.summary
    out = []
    rec = s["recording"]
    out.append(
        f"{rec.get('source') or 'log'}: {rec['duration_s']:.0f} s at {rec['fs_hz']:g} Hz, "
        f"{len(rec['channels'])} channels ({', '.join(rec['channels'])}), {rec['n_records']} records of "
        f"{s['settings']['record_s']:g} s."
    )
    for name, ch in s["channels"].items():
        if ch["body"] != "carbody" or ch["direction"] != "lateral":
            continue
        dom = ch.get("dominant_frequency") or {}
        if dom.get("freq_hz"):
            out.append(
                f"{name}: dominant frequency in {dom['band_hz'][0]:g}-{dom['band_hz'][1]:g} Hz is "
                f"{dom['freq_hz']:.3f} Hz ({'a clear peak' if dom['is_clear'] else 'no clear peak'}, "
                f"{dom['prominence']:.1f}x the band median)."
            )
        sp = ch.get("sperling") or {}
        if sp.get("n"):
            out.append(
                f"{name}: lateral Sperling index median {sp['median']:.2f}, 95th percentile {sp['p95']:.2f}, "
                f"max {sp['max']:.2f}; {100 * sp['share_above_2_5']:.0f} % of records above 2.5."
            )
        elif sp.get("not_evaluated"):
            out.append(f"{name}: Sperling index not evaluated: {sp['not_evaluated']}")
    sw = s["swaying"]
    if sw["detected"]:
        txt = f"Swaying: {sw['n_episodes']} episode(s), {sw['total_duration_s']:.0f} s in total"
        if sw.get("frequency_hz"):
            txt += f", at {sw['frequency_hz']:.3f} Hz"
        if sw.get("speed_mps_range"):
            lo, hi = sw["speed_mps_range"]
            txt += f", at {lo * KMH:.0f}-{hi * KMH:.0f} km/h"
        if sw.get("latitude_deg_range"):
            lo, hi = sw["latitude_deg_range"]
            txt += f", latitude {lo:.4f}-{hi:.4f}°"
        out.append(txt + ".")
    else:
        out.append("Swaying: no swaying episode detected.")
    for name, ch in s["channels"].items():
        bi = ch.get("bogie_instability")
        if bi and "exceeded" in bi:
            out.append(
                f"{name}: bogie instability criterion ({bi['limit_mps2']:g} m/s², {bi['n_consecutive']} "
                f"consecutive peaks) {'EXCEEDED' if bi['exceeded'] else 'not exceeded'} "
                f"(longest run {bi['max_consecutive']} peaks)."
            )
    out += comfort_text(s)
    n_q = len([q for q in s["data_quality"] if q.get("severity", "warning") != "info"])
    if n_q:
        out.append(f"Data quality: {n_q} finding(s); see the data-quality section.")
    return out


def comfort_text(s: dict) -> list[str]:
    """Key findings of the EN 12299 / ISO 2631 comfort evaluation (``--comfort``)."""
    c = s.get("comfort")
    if not c:
        return []
    out = [f"{m} comfort not evaluated: {why}" for m, why in c.get("not_evaluated", {}).items()]
    for pos, mc in (c.get("en12299") or {}).get("mean_comfort", {}).items():
        if mc.get("n_mv_max") is not None:
            out.append(f"{pos}: EN 12299 mean comfort N_MV max {mc['n_mv_max']:.2f} ({mc['grade_of_max']}) "
                       f"over {mc['n_zones_evaluated']} zone(s) of 5 min (Wb variant {c['wb_variant']}).")
        else:
            out.append(f"{pos}: EN 12299 mean comfort not evaluated (no complete valid 5 min zone).")
    for pos, tv in (c.get("iso2631") or {}).get("total_value", {}).items():
        out.append(f"{pos}: ISO 2631 total value a_v {tv['a_v_mps2']:.3f} m/s² ({tv['reaction']}).")
    return out


def comfort_section(s: dict) -> Section | None:
    """Table of per-channel EN 12299 Cc and ISO 2631 a_w, crest factor, VDV and MTVV."""
    c = s.get("comfort")
    if not c:
        return None
    rows = []
    for name, ch in s["channels"].items():
        cm = ch.get("comfort") or {}
        en, iso = cm.get("en12299") or {}, cm.get("iso2631") or {}
        if not (en or iso):
            continue
        cc = en.get("cc_mps2") or {}
        rows.append([name, en.get("weighting"), cc.get("median"), cc.get("p95"), cc.get("max"),
                     iso.get("weighting"), iso.get("a_w_mps2"), iso.get("crest_factor"),
                     iso.get("vdv_mps1p75"), iso.get("mtvv_mps2"), iso.get("basic_method_valid")])
    sec = Section("Ride comfort (EN 12299, ISO 2631)")
    for line in comfort_text(s):
        sec.text(line)
    if rows:
        sec.table(["channel", "EN weighting", "Cc median [m/s²]", "Cc p95 [m/s²]", "Cc max [m/s²]",
                   "ISO weighting", "a_w [m/s²]", "crest factor", "VDV [m/s^1.75]", "MTVV [m/s²]",
                   "basic method valid"], rows,
                  caption="Cc: 5 s rms of the weighted floor acceleration per record (EN 12299 6.7.1); "
                          "a_w, crest factor, VDV, MTVV per ISO 2631-1 over the valid records. Weightings "
                          "and what is not confirmed: docs/comfort.md.")
    return sec


def build_sections(result: AnalysisResult) -> list[Section]:
    s = result.summary
    key = Section("Key findings").bullets(findings_text(result))
    figs = Section("Figures")
    lat_ch = channels_of(result.channel_names, body="carbody", axis="y")
    for n in lat_ch or result.channel_names[:1]:
        figs.figure(f"time_history_{n}", figure_png(plot_time_history(result, n)),
                    f"{n}: time history with the enlarged window (cf. the study's Fig. 1c)")
        figs.figure(f"spectrum_{n}", figure_png(plot_spectrum(result, n)),
                    f"{n}: spectrum with the dominant frequency (cf. Fig. 1d)")
        figs.figure(f"stft_{n}", figure_png(plot_stft(result, n)), f"{n}: STFT (cf. Fig. 1a)")
    if any(c.endswith("__sperling") for c in result.windows.columns):
        figs.figure("sperling_along_run", figure_png(plot_sperling_along(result)),
                    "Sperling index per 5 s record with the 2.5 limit (cf. Fig. 1b)")
        figs.figure("sperling_vs_speed", figure_png(plot_sperling_vs_speed(result)),
                    "Sperling index against speed (cf. Fig. 16)")
    figs.figure("where_swaying", figure_png(plot_where(result)),
                "Speed and swaying-band amplitude along the line; red: records in swaying episodes")
    chan = Section("Channels")
    rows = []
    for n, ch in s["channels"].items():
        dom = ch.get("dominant_frequency") or {}
        sp = ch.get("sperling") or {}
        rows.append([n, ch["direction"], ch["n_valid_records"], dom.get("freq_hz"), dom.get("is_clear"),
                     sp.get("median"), sp.get("p95"), sp.get("max"),
                     None if sp.get("share_above_2_5") is None else 100 * sp["share_above_2_5"]])
    chan.table(["channel", "direction", "valid records", "dominant f [Hz]", "clear peak",
                "W median", "W p95", "W max", "% records W > 2.5"], rows,
               caption="Dominant frequency from the run's Welch PSD in the swaying band; "
                       "Sperling per GB/T 5599-2019, 5 s records.")
    sections = [key, figs, chan]
    speed_rows = []
    for n, ch in s["channels"].items():
        for b in ch.get("by_speed") or []:
            speed_rows.append([n, f"{b['speed_kmh_low']:.0f}-{b['speed_kmh_high']:.0f}", b["n_records"],
                               b.get("sperling_median"), b.get("sperling_p95"), b.get("dominant_freq_hz"),
                               b.get("is_clear")])
    if speed_rows:
        sections.append(Section("Against speed").table(
            ["channel", "speed [km/h]", "records", "W median", "W p95", "dominant f [Hz]", "clear peak"],
            speed_rows,
            caption="Per 10 km/h speed bin; the frequency is the peak of the Welch PSD over the bin's "
                    "contiguous records (needs at least one 20 s segment). A hunting (kinematic) "
                    "frequency rises with speed, a carbody mode stays put."))
    eps_rows = []
    for n, ch in s["channels"].items():
        for e in ch.get("episodes") or []:
            eps_rows.append([n, e["start_s"], e["end_s"], e["duration_s"], e["dominant_freq_hz"],
                             e["peak_mps2"], e.get("peak_sperling"),
                             None if e.get("speed_mps_min") is None else e["speed_mps_min"] * KMH,
                             None if e.get("speed_mps_max") is None else e["speed_mps_max"] * KMH,
                             e.get("latitude_deg_min"), e.get("latitude_deg_max")])
    if eps_rows:
        sections.append(Section("Swaying episodes").table(
            ["channel", "start [s]", "end [s]", "duration [s]", "f [Hz]", "peak [m/s²]", "peak W",
             "v min [km/h]", "v max [km/h]", "lat min [°]", "lat max [°]"], eps_rows))
    comfort = comfort_section(s)
    if comfort is not None:
        sections.append(comfort)
    q = Section("Data quality")
    if s["data_quality"]:
        q.table(["kind", "message", "channel", "from [s]", "to [s]"],
                [[d["kind"], d["message"], d.get("channel"), d.get("start_s"), d.get("end_s")]
                 for d in s["data_quality"]])
    else:
        q.text("No findings: no gaps, repeated samples, clock jumps, clipping or assumed units were detected.")
    sections.append(q)
    hist = Section("Processing history").bullets(s.get("history") or ["(none recorded)"])
    sections.append(hist)
    return sections


def write_analysis_report(result: AnalysisResult, out_dir: Path | str) -> Path:
    """Write the PNG figures and ``report.html`` into ``out_dir``."""
    rec = result.summary["recording"]
    md = rec.get("metadata") or {}
    who = ", ".join(f"{k} {v}" for k, v in md.items() if k in ("vehicle", "car", "car_position", "direction"))
    subtitle = f"{rec.get('source') or ''} {('(' + who + ')') if who else ''} - carsway {result.summary['carsway_version']}"
    return write_report(out_dir, "report.html", "carsway analysis report", subtitle, build_sections(result))


def rerender(folder: Path | str) -> Path:
    """``carsway report``: load saved analysis results and write the figures and page again."""
    from carsway.outputs import prepare_output_dir

    folder = prepare_output_dir(folder)
    return write_analysis_report(AnalysisResult.load(folder), folder)
