"""``carsway conicity``: contact geometry and equivalent conicity from wheel and rail profiles."""

from __future__ import annotations

import re
import sys

import click
import numpy as np

from carsway.errors import ParameterError

_LEN_UNITS = {"mm": 1e-3, "m": 1.0, "cm": 1e-2}


def parse_length(text: str, default_unit: str = "mm") -> float:
    """``'1435mm'``, ``'1.435m'``, ``'1435'`` (default unit) -> metres."""
    m = re.fullmatch(r"\s*([-+]?\d*\.?\d+(?:[eE][-+]?\d+)?)\s*(mm|cm|m)?\s*", str(text))
    if not m:
        raise click.BadParameter(f"{text!r} is not a length; write e.g. 1435mm or 1.435m")
    return float(m.group(1)) * _LEN_UNITS[m.group(2) or default_unit]


def parse_inclination(text: str) -> float:
    """``'1/40'``, ``'1:40'``, ``'0.025'`` or ``'0'`` -> angle [rad]."""
    t = str(text).strip()
    m = re.fullmatch(r"1\s*[/:]\s*(\d*\.?\d+)", t)
    try:
        slope = 1.0 / float(m.group(1)) if m else float(t)
    except (ValueError, ZeroDivisionError):
        raise click.BadParameter(f"{text!r} is not an inclination; write 1/40, 1:20 or 0.025") from None
    return float(np.arctan(slope))


def parse_amplitudes(text: str) -> np.ndarray:
    """``'1..8mm'`` (0.5 mm steps), ``'1..8:0.25mm'`` or ``'1,2,3mm'`` -> metres."""
    t = str(text).strip()
    unit = 1e-3
    for u in ("mm", "m"):
        if t.endswith(u):
            unit, t = _LEN_UNITS[u], t[: -len(u)]
            break
    m = re.fullmatch(r"\s*(\d*\.?\d+)\s*\.\.\s*(\d*\.?\d+)\s*(?::\s*(\d*\.?\d+))?\s*", t)
    try:
        if m:
            a, b = float(m.group(1)), float(m.group(2))
            step = float(m.group(3)) if m.group(3) else 0.5 * 1e-3 / unit
            vals = np.arange(a, b + step / 2, step)
        else:
            vals = np.array([float(v) for v in t.split(",") if v.strip()])
    except ValueError:
        raise click.BadParameter(f"{text!r}: write amplitudes as 1..8mm, 1..8:0.25mm or 1,2,3mm") from None
    if vals.size == 0 or np.any(vals <= 0):
        raise click.BadParameter(f"{text!r}: amplitudes must be positive")
    return vals * unit


def _load(spec: str, kind: str):
    from pathlib import Path

    from carsway.model.wheelrail import PRESETS, preset_profile, read_profile

    if spec.strip().lower() in PRESETS and not Path(spec).exists():
        prof = preset_profile(spec)
        if prof.kind != kind:
            raise ParameterError(f"preset {spec!r} is a {prof.kind} profile, given where a {kind} is expected")
        return prof
    if not Path(spec).exists():
        raise ParameterError(f"{spec}: no such file and not a preset; presets are {', '.join(sorted(PRESETS))}")
    return read_profile(spec, kind)


@click.command()
@click.argument("wheel")
@click.argument("rail")
@click.option("--wheel-right", help="Right wheel profile (file or preset); default: same as WHEEL.")
@click.option("--rail-right", help="Right rail profile (file or preset); default: same as RAIL.")
@click.option("--inclination", default="1/40", show_default=True,
              help="Rail inclination towards the track centre (1/40, 1:20, 0.025, 0 for none).")
@click.option("--gauge", default="1435mm", show_default=True, help="Track gauge at 14 mm below the rail top.")
@click.option("--b2b", "back_to_back", default="1360mm", show_default=True, help="Wheel back-to-back distance.")
@click.option("--wheel-diameter", default="920mm", show_default=True, help="Wheel diameter at the taping line.")
@click.option("--wheel-diameter-right", help="Right wheel diameter; default: same as --wheel-diameter.")
@click.option("--amplitudes", default="1..8mm", show_default=True,
              help="Wheelset amplitudes: 1..8mm (0.5 mm steps), 1..8:0.25mm or 1,2,3mm.")
@click.option("--y-max", default="10mm", show_default=True, help="Largest lateral displacement of the table.")
@click.option("--y-step", default="0.1mm", show_default=True, help="Lateral displacement step of the table.")
@click.option("--method", "methods", default="harmonic,klingel", show_default=True,
              help="Conicity methods, comma separated: harmonic, klingel, regression, secant (first = headline).")
@click.option("--new-wheel", help="New profile of WHEEL (file or preset) to compute the wear depth against.")
@click.option("--out", "out_dir", required=True, help="Output folder (created; see docs/conicity.md).")
@click.option("--force", is_flag=True, help="Write into an existing folder carsway did not create.")
def conicity(wheel, rail, wheel_right, rail_right, inclination, gauge, back_to_back, wheel_diameter,
             wheel_diameter_right, amplitudes, y_max, y_step, methods, new_wheel, out_dir, force):
    """Contact geometry and EN 15302 equivalent conicity of WHEEL on RAIL.

    WHEEL and RAIL are profile files (plain CSV or MiniProf, mm; conventions in
    docs/conicity.md) or presets: s1002, s1002-worn, 60e1.  Writes conicity.csv,
    contact_table.csv (read by the vehicle model), summary.json and PNG figures
    into --out, and prints the conicity at 3 mm and the curve.
    """
    from pathlib import Path

    from carsway.model.wheelrail import TrackSetup, contact_geometry, equivalent_conicity, wear_depth
    from carsway.model.wheelrail.conicity import METHODS
    from carsway.outputs import prepare_output_dir, write_json_atomic, write_text_atomic
    from carsway.report import wheelrail_figures as figs

    method_list = [m.strip() for m in methods.split(",") if m.strip()]
    bad = [m for m in method_list if m not in METHODS]
    if bad or not method_list:
        raise click.BadParameter(f"unknown method(s) {bad}; choose from {', '.join(METHODS)}", param_hint="--method")
    amps = parse_amplitudes(amplitudes)
    d_l = parse_length(wheel_diameter)
    d_r = parse_length(wheel_diameter_right) if wheel_diameter_right else d_l
    setup = TrackSetup(inclination_rad=parse_inclination(inclination), gauge_m=parse_length(gauge),
                       b2b_m=parse_length(back_to_back), r0_left_m=d_l / 2, r0_right_m=d_r / 2)
    wl = _load(wheel, "wheel")
    rl = _load(rail, "rail")
    wr = _load(wheel_right, "wheel") if wheel_right else wl
    rr = _load(rail_right, "rail") if rail_right else rl
    inputs = [p for p in (wheel, rail, wheel_right, rail_right, new_wheel) if p and Path(p).exists()]
    out = prepare_output_dir(out_dir, force=force, inputs=inputs)
    click.echo(f"contact search: {wl.name}/{rl.name} (left), {wr.name}/{rr.name} (right) ...", err=True)
    geom = contact_geometry(wl, rl, wr, rr, setup=setup, y_max_m=parse_length(y_max), y_step_m=parse_length(y_step))
    label = f"{wl.name}/{rl.name}" + ("" if (wr is wl and rr is rl) else f" | {wr.name}/{rr.name}")
    con = equivalent_conicity(geom.y_m, geom.delta_r_m, amps, methods=method_list, source=label)

    table = geom.to_contact_table()
    incl = f"1:{1 / np.tan(setup.inclination_rad):.0f}" if setup.inclination_rad > 0 else "none"
    header = (f"carsway conicity: wheel {wl.source or wl.name}, rail {rl.source or rl.name}; "
              f"right wheel {wr.source or wr.name}, right rail {rr.source or rr.name}\n"
              f"inclination {incl}, gauge {setup.gauge_m * 1e3:g} mm, back-to-back {setup.b2b_m * 1e3:g} mm, "
              f"wheel diameters {d_l * 1e3:g}/{d_r * 1e3:g} mm")
    table.write_csv(out / "contact_table.csv", comment=header)
    write_text_atomic(out / "conicity.csv", f"# {header.splitlines()[0]}\n" + con.to_pandas().to_csv(
        index=False, float_format="%.6g"))
    figs.save_png(figs.plot_profiles_contact(geom, side="left"), out / "contact_pairs_left.png")
    if wr is not wl or rr is not rl:
        figs.save_png(figs.plot_profiles_contact(geom, side="right"), out / "contact_pairs_right.png")
    figs.save_png(figs.plot_delta_r(geom), out / "delta_r.png")
    figs.save_png(figs.plot_conicity(con), out / "conicity.png")
    wear_info = None
    if new_wheel:
        wear = wear_depth(wl, _load(new_wheel, "wheel"))
        write_text_atomic(out / "wear.csv", wear.to_pandas().to_csv(index=False, float_format="%.6g"))
        figs.save_png(figs.plot_wear(wear), out / "wear.png")
        wear_info = {"max_depth_m": wear.max_depth_m, "at_m": wear.max_depth_at_m, "notes": list(wear.notes)}

    headline = method_list[0]
    c3 = {m: con.at(3e-3, m) for m in method_list}
    summary = {
        "wheel_left": wl.source or wl.name, "rail_left": rl.source or rl.name,
        "wheel_right": wr.source or wr.name, "rail_right": rr.source or rr.name,
        "inclination_rad": setup.inclination_rad, "gauge_m": setup.gauge_m, "b2b_m": setup.b2b_m,
        "r0_left_m": setup.r0_left_m, "r0_right_m": setup.r0_right_m,
        "conicity_at_3mm": c3, "table_range_m": list(table.range_m),
        "events": [{k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in ev.items()}
                   for ev in geom.events],
        "notes": list(geom.notes) + list(con.notes) + [n for p in (wl, rl, wr, rr) for n in p.notes],
        "wear": wear_info,
    }
    write_json_atomic(out / "summary.json", summary)

    lines = [header.splitlines()[1],
             "equivalent conicity at 3 mm: " + ", ".join(f"{v:.3f} ({m})" for m, v in c3.items()),
             "amplitude_mm  " + "  ".join(f"{m:>10}" for m in method_list)]
    for i, a in enumerate(con.amplitude_m):
        lines.append(f"{a * 1e3:12.2f}  " + "  ".join(f"{con.conicity[m][i]:10.4f}" for m in method_list))
    jumps = sorted({round(ev["y_m"] * 1e3, 1) for ev in geom.events if ev["kind"] == "jump"})
    if jumps:
        lines.append("contact-point jumps at y = " + ", ".join(f"{j:g}" for j in jumps) + " mm")
    if wear_info:
        lines.append(f"max wear depth {wear_info['max_depth_m'] * 1e3:.2f} mm at {wear_info['at_m'] * 1e3:.1f} mm "
                     "from the flange back")
    for n in summary["notes"]:
        if not n.startswith("read as"):
            lines.append(f"note: {n}")
    lines.append(f"wrote {out}/ (contact_table.csv, conicity.csv, summary.json, *.png); headline method {headline}")
    click.echo("\n".join(lines))
    sys.stdout.flush()
