"""``carsway fleet`` through CliRunner and as a real subprocess; the fleet report."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from carsway.cli.main import cli
from carsway.fleet import FleetDataset, read_maintenance, run_fleet, summarise
from carsway.report.fleet_report import plot_by_segment, plot_by_speed, plot_trend, write_fleet_report
from tests.fleet.conftest import N_LOGS

EXE = str(Path(sys.executable).with_name("carsway"))


def test_analyze_partial_run_output_and_exit_code(demo, demo_src, tmp_path):
    (demo / "broken.parquet").write_bytes(b"PAR1" + b"\x00" * 64)
    out = tmp_path / "fleet"
    res = CliRunner().invoke(cli, ["fleet", "analyze", str(demo), "--out", str(out), "-j", "2",
                                   "--maintenance", str(demo_src.maintenance_csv)])
    assert res.exit_code == 3, res.output
    assert res.stdout.splitlines()[0] == (f"Fleet: {N_LOGS + 1} logs: {N_LOGS} analysed, 0 skipped (already in "
                                          "the dataset), 1 failed")
    assert f"fleet: {N_LOGS + 1} logs in " in res.stderr and " s on process pool (2 workers)" in res.stderr
    assert "Swaying share of records: EMU-02" in res.stdout
    assert "Trend: swaying share vs days since re-profiling: Spearman rho" in res.stdout
    assert f"Report: {out / 'report' / 'fleet-report.html'}" in res.stdout
    # progress and failures on stderr, never on stdout
    assert f"fleet: {N_LOGS + 1}/{N_LOGS + 1} logs (done {N_LOGS}, skipped 0, failed 1)" in res.stderr
    assert f"Failed: {demo / 'broken.parquet'}: not a readable Parquet file" in res.stderr
    assert "Failed" not in res.stdout
    html = (out / "report" / "fleet-report.html").read_text()
    for title in ("Run overview", "Failed logs (1)", "Vehicles", "Along the route", "By speed",
                  "Swaying since wheel re-profiling"):
        assert f"<h2>{title}</h2>" in html, title
    assert html.count("data:image/png;base64,") == 5
    # the re-run skips everything and still says partial (the broken log still fails)
    res = CliRunner().invoke(cli, ["fleet", "analyze", str(demo), "--out", str(out), "-j", "1", "--json",
                                   "--no-report"])
    doc = json.loads(res.stdout)
    assert res.exit_code == 3 and doc["counts"] == {"total": N_LOGS + 1, "done": 0, "skipped": N_LOGS, "failed": 1}
    assert doc["failures"][0]["path"] == str(demo / "broken.parquet") and doc["report"] is None
    res = CliRunner().invoke(cli, ["fleet", "status", str(out), "--json"])
    assert json.loads(res.stdout)["counts"] == {"done": N_LOGS, "failed": 1, "duplicate": 0}


def test_subprocess_exit_codes(demo, tmp_path):
    out = tmp_path / "fleet"
    p = subprocess.run([EXE, "fleet", "analyze", str(demo), "--out", str(out), "-j", "2", "--no-report"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert f"Fleet: {N_LOGS} logs: {N_LOGS} analysed" in p.stdout
    res = CliRunner().invoke(cli, ["fleet", "analyze", str(tmp_path / "nothing*.csv"), "--out", str(out)])
    assert res.exit_code == 1 and res.stderr.startswith("Error: ") and len(res.stderr.strip().splitlines()) == 1
    res = CliRunner().invoke(cli, ["fleet", "report", str(out), "--segment", "distance:5000", "--speed-bin", "40"])
    assert res.exit_code == 0, res.output
    assert (out / "report" / "fleet_by_segment.png").stat().st_size > 1000
    html = (out / "report" / "fleet-report.html").read_text()
    assert "segments of 5000 m (distance_m)" in html and "120 - 160" in html  # 40 km/h speed bins


@pytest.mark.parametrize("args, message", [
    (["--segment", "station:3"], "--segment must be latitude"),
    (["--segment", "latitude:-1"], "must be positive"),
    (["--jobs", "0"], "--jobs"),
    (["--scheduler", "tcp://127.0.0.1:1", "--jobs", "2"], "--jobs sets the local pool"),
])
def test_usage_errors(demo, tmp_path, args, message):
    res = CliRunner().invoke(cli, ["fleet", "analyze", str(demo), "--out", str(tmp_path / "o"), *args])
    assert res.exit_code == 2 and message in res.output


def test_unreachable_scheduler_is_one_line(demo, tmp_path):
    import dask

    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):  # dask's own setting
        res = CliRunner().invoke(cli, ["fleet", "analyze", str(demo), "--out", str(tmp_path / "o"), "--scheduler",
                                       "tcp://127.0.0.1:9"])
    assert res.exit_code == 1 and res.stderr.startswith("Error: cannot reach the Dask scheduler at tcp://127.0.0.1:9")
    assert len(res.stderr.splitlines()) == 1 and not (tmp_path / "o").exists()  # nothing created


def test_help_documents_partial_exit_code():
    res = CliRunner().invoke(cli, ["fleet", "analyze", "--help"])
    text = " ".join(res.output.split())
    assert "3 partial: some logs failed" in text and "--scheduler" in text and "--jobs" in text


def test_demo_data_command(tmp_path):
    res = CliRunner().invoke(cli, ["fleet", "demo-data", str(tmp_path / "d"), "--logs", "3", "--vehicles", "2",
                                   "--duration", "60", "--bad", "2"])
    assert res.exit_code == 0, res.output
    assert len(list((tmp_path / "d" / "logs").rglob("EMU-*.parquet"))) == 3
    assert len(list((tmp_path / "d" / "logs" / "broken").iterdir())) == 2
    m = read_maintenance(tmp_path / "d" / "maintenance.csv")
    assert set(m["vehicle"]) == {"EMU-01", "EMU-02"}


def test_report_figures_take_axes(demo_src, tmp_path):
    out = tmp_path / "fleet"
    run_fleet([demo_src.logs_dir], out, jobs=2, summarise=False)
    s = summarise(FleetDataset(out), maintenance=read_maintenance(demo_src.maintenance_csv))
    from carsway.report.html import new_figure

    fig, axes = new_figure(8, 6, 2, 1)
    assert plot_by_segment(s, axes) is None and axes[0].get_ylabel() == "lateral Sperling p95"
    assert len(axes[0].lines) == 4  # two vehicles, the fleet, the 2.5 limit
    fig, axes = new_figure(8, 6, 2, 1)
    plot_by_speed(s, axes)
    assert axes[1].get_xlabel() == "speed [km/h]"
    fig, axes = new_figure(8, 4, 1, 2)
    plot_trend(s, "sway_share", axes)
    assert axes[0].get_xlabel() == "days since re-profiling"
    path = write_fleet_report(s, tmp_path, dataset=out)
    assert path.name == "fleet-report.html" and (tmp_path / "fleet_trend_sway.png").exists()
    shutil.rmtree(out)
