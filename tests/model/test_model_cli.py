"""carsway stability / simulate / critical-speed / reproduce-study through CliRunner and as a subprocess."""

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
from click.testing import CliRunner

from carsway.cli.main import cli

ROOT = Path(__file__).resolve().parents[2]


def _run(args):
    return CliRunner().invoke(cli, args, catch_exceptions=False)


def test_stability_writes_tables_figures_and_json(tmp_path):
    out = tmp_path / "stab"
    r = _run(["stability", "--speeds", "150,200,250", "--dofs", "17", "--set", "linear.yaw_damping_fraction=0.27",
              "--sweep", "contact.conicity=0.02:0.05:4", "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    summary = json.loads(r.output)
    assert summary["vehicle"] == "original" and summary["min_damping_ratio"] < 0
    assert summary["mode"].startswith("carbody")
    for name in ("modes.csv", "min_damping.csv", "sweep_contact-conicity.csv", "sweep_contact-conicity.png",
                 "min_damping_vs_speed.png", "summary.json"):
        assert (out / name).exists(), name
    sweep = pd.read_csv(out / "sweep_contact-conicity.csv")
    assert len(sweep) == 12 and set(sweep.columns) >= {"value", "speed_kmh", "min_damping_ratio", "label"}


def test_simulate_writes_a_log_and_prints_a_summary(tmp_path):
    out = tmp_path / "sim"
    r = _run(["simulate", "--speed-kmh", "160", "--duration", "6", "--dofs", "17", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "dominant" in r.output and "log.parquet" in r.output
    for name in ("log.parquet", "gps.csv", "states.parquet", "summary.json", "run.png"):
        assert (out / name).exists(), name
    log = pd.read_parquet(out / "log.parquet")
    assert "time_s" in log.columns and "carbody_front_y" in log.columns


def test_simulate_speed_profile_and_usage_errors(tmp_path):
    prof = tmp_path / "speed.csv"
    prof.write_text("distance_m,speed_mps\n0,40\n200,50\n")
    r = _run(["simulate", "--speed-profile", str(prof), "--dofs", "17", "--no-figures", "--out", str(tmp_path / "a")])
    assert r.exit_code == 0, r.output
    r = _run(["simulate", "--out", str(tmp_path / "b")])
    assert r.exit_code == 2 and "exactly one of --speed-kmh and --speed-profile" in r.output
    r = _run(["simulate", "--speed-kmh", "0", "--duration", "2", "--out", str(tmp_path / "c")])
    assert r.exit_code == 1 and "not positive" in r.output


def test_bad_parameter_file_is_one_line_error(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('base = "original"\n[yaw_damper]\nc1_nspm = { value = 2360.0, source = "kN by mistake" }\n')
    r = _run(["stability", "--vehicle", str(bad), "--speeds", "200", "--out", str(tmp_path / "o")])
    assert r.exit_code == 1
    assert "did you mean kN*s/m?" in r.output and r.output.count("\n") == 1


def test_critical_speed_cli_short_run(tmp_path):
    out = tmp_path / "cs"
    r = _run(["critical-speed", "--vehicle", "original", "--start-kmh", "250", "--stop-kmh", "150",
              "--step-kmh", "50", "--refine-kmh", "50", "--step-s", "3", "--record-s", "1", "--out", str(out),
              "--json"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.output)["vehicles"][0]
    assert s["vehicle"] == "original" and s["nonlinear_critical_speed_kmh"] is not None
    table = pd.read_csv(out / "limit_cycle.csv")
    assert list(table.speed_kmh.round()) == [250, 200, 150]
    assert (out / "limit_cycle.png").exists()


def test_reproduce_study_linear_only(tmp_path):
    out = tmp_path / "study"
    r = _run(["reproduce-study", "--linear-only", "--quick", "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    numbers = json.loads(r.output)["linear"]
    assert 0.025 < numbers["fig8_crossing_conicity_27pct"] < 0.040
    for name in ("fig6.png", "fig7.png", "fig8.png"):
        assert (out / name).stat().st_size > 10_000


def test_subprocess_stability_help_and_error_exit_code(tmp_path):
    r = subprocess.run([sys.executable, "-m", "carsway.cli.main", "stability", "--speeds", "0", "--out",
                        str(tmp_path / "x")], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 1 and r.stderr.startswith("Error:") and "not positive" in r.stderr
    r = subprocess.run([sys.executable, "-m", "carsway.cli.main", "critical-speed", "--help"],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0 and "speed-deceleration" in r.stdout
