"""``carsway diagnose``: where the model and the recordings differ, which physics is missing, the fit improved."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from carsway.cli.common import build_read_options, read_options_decorators
from carsway.errors import EXIT_PARTIAL, CarswayError, ChannelError
from carsway.outputs import check_not_input, prepare_output_dir


def _read_sensors(path: Path) -> dict:
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ChannelError(f"{path}: cannot read the sensors table ({exc})") from None
    table = doc.get("sensors", doc)
    if not isinstance(table, dict) or not all(isinstance(v, dict) for v in table.values()):
        raise ChannelError(f"{path}: expected [sensors.<channel>] tables with body, x_m, z_m (y_m optional)")
    return table


def _read_recording(log: Path, fmt, options, gps_log, gps_offset):
    from carsway.ingest import read_log
    from carsway.recording import Recording

    rec = read_log(log, format=fmt, options=options)
    if not isinstance(rec, Recording):
        raise CarswayError(f"{log}: holds no acceleration channels (a GPS-only log?); pass the accelerometer log")
    if gps_log is not None:
        from carsway.ingest.gpsalign import attach_gps

        rec = attach_gps(rec, gps_log, offset_s=gps_offset)
    return rec


def _overlay_seconds(value: float) -> float:
    """DiagnoseConfig's own check of ``sim_report_s``, reported as a usage error of the option."""
    from carsway.diagnose.config import DiagnoseConfig
    from carsway.errors import ParameterError

    try:
        DiagnoseConfig(sim_report_s=value)
    except ParameterError as exc:
        raise click.BadParameter(str(exc)) from None
    return value


@click.command()
@click.argument("logs", nargs=-1, required=True, type=click.Path(exists=True, path_type=Path))
@click.option("--vehicle", required=True, metavar="PARAMS",
              help="Baseline vehicle: a preset (original, optimized) or a parameter file (TOML).")
@click.option("--gps", "gps_path", type=click.Path(exists=True, path_type=Path),
              help="Separate GPS log (NMEA, GPX, CSV) for the accelerometer log(s).")
@click.option("--gps-format", metavar="NAME", help="Force the GPS reader.")
@click.option("--gps-offset", type=float, metavar="SECONDS", help="Add this offset to GPS times.")
@read_options_decorators(vehicle_name=False)
@click.option("--out", "out_dir", type=click.Path(path_type=Path),
              help="Output folder (default: <first log name>-diagnosis).")
@click.option("--force", is_flag=True, help="Write into an existing folder carsway did not create.")
@click.option("--speed-bin", "speed_bin_kmh", type=float, default=20.0, show_default=True,
              help="Width of the speed bins [km/h].")
@click.option("--backend", type=click.Choice(["auto", "simulation", "spectral"]), default="auto", show_default=True,
              help="Model for the decision: the nonlinear time simulation or the spectral model alone.")
@click.option("--track-spectrum", default="tbt3352", show_default=True,
              type=click.Choice(["tbt3352", "german-low", "german-high", "fra-5", "fra-6"]),
              help="Track irregularity spectrum the model assumes (its level and slope are fitted).")
@click.option("--sensors", "sensors_path", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="TOML table [sensors.<channel>] with body, x_m, y_m, z_m overriding the default positions.")
@click.option("--no-sensor-gravity", is_flag=True,
              help="The accelerometers do not measure the gravity component of the body roll.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the simulated track.")
@click.option("--overlay-seconds", type=float, default=400.0, show_default=True, metavar="SECONDS",
              callback=lambda ctx, param, v: _overlay_seconds(v),
              help="Simulated time per speed bin of the before/after models the report draws and compares by "
                   "Sperling index (0: the decision's own 100 s, faster but noisier).")
@click.option("--no-figures", is_flag=True, help="Write diagnosis.json and the tables only.")
@click.option("--json", "as_json", is_flag=True, help="Print diagnosis.json on stdout instead of the summary.")
def diagnose(logs, vehicle, gps_path, gps_format, gps_offset, out_dir, force, speed_bin_kmh, backend,
             track_spectrum, sensors_path, no_sensor_gravity, seed, overlay_seconds, no_figures, as_json, **kw):
    """Diagnose what the vehicle model misses, from the recorded LOGS (one or more passes).

    Compares the recordings with the baseline vehicle per speed bin, locates the
    mismatch, re-tunes the file's parameters within their stated uncertainty,
    fits the catalogue's candidate mechanisms and reports one of three outcomes:
    nothing is missing, a named mechanism (with its fitted parameters), or an
    unexplained residual. Writes diagnosis.json, vehicle-diagnosed.toml, tables,
    figures and report.html into --out. Exit code 3 when only part of the
    diagnosis could be made (the reason is printed).
    """
    from carsway.diagnose import DiagnoseConfig
    from carsway.diagnose import diagnose as run

    fmt = kw.pop("fmt", None)
    options = build_read_options(kw)
    sensors = _read_sensors(sensors_path) if sensors_path else {}
    config = DiagnoseConfig(speed_bin_kmh=speed_bin_kmh, backend=backend, track_spectrum=track_spectrum,
                            sensors=sensors, sensor_gravity=not no_sensor_gravity, seed=seed,
                            sim_report_s=overlay_seconds)
    inputs = list(logs) + ([gps_path] if gps_path else []) + ([sensors_path] if sensors_path else [])
    out_dir = prepare_output_dir(out_dir or Path(f"{Path(logs[0]).stem}-diagnosis"), force=force, inputs=inputs)
    for name in ("diagnosis.json", "report.html", "vehicle-diagnosed.toml"):
        check_not_input(out_dir / name, inputs)
    gps_log = None
    if gps_path:
        from carsway.cli.analyze import _read_gps

        gps_log = _read_gps(gps_path, gps_format)
    recs = [_read_recording(p, fmt, options, gps_log, gps_offset) for p in logs]

    def progress(msg):
        if sys.stderr.isatty():
            click.echo(f"diagnose: {msg}", err=True)

    diag = run(recs, vehicle, config, progress=progress)
    from carsway.diagnose.output import report_tables, write_diagnosis

    write_diagnosis(diag, out_dir)
    d = json.loads((out_dir / "diagnosis.json").read_text(encoding="utf-8"))
    if not no_figures:
        from carsway.report.diagnose_report import write_diagnosis_report

        write_diagnosis_report(d, report_tables(diag), out_dir)
    if as_json:
        click.echo(json.dumps(d, indent=2))
    else:
        from carsway.report.diagnose_report import summary_lines

        for line in summary_lines(d):
            click.echo(line)
        click.echo(f"Results: {out_dir}/" + ("" if no_figures else " (report.html)"))
    if diag.partial:
        click.get_current_context().exit(EXIT_PARTIAL)
