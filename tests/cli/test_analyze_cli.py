"""carsway analyze / report / formats through CliRunner and as real subprocesses."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from carsway import synth
from carsway.cli.main import cli

REPO = Path(__file__).resolve().parents[2]
CARSWAY = str(Path(sys.executable).with_name("carsway"))


@pytest.fixture(scope="module")
def small_logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("logs")
    rec = synth.synthetic_run(synth.RunSpec(duration_s=90.0, fs_hz=200.0, sway_amp_mps2=0.5,
                                            vmax_kmh=180, accel_mps2=1.2, seed=5))
    synth.write_csv_log(rec, d / "run one.csv")  # a path with a space
    synth.write_nmea(rec.gps, rec.start_time_utc, d / "run one.nmea")
    return d


def test_analyze_writes_everything_and_prints_a_summary(small_logs, tmp_path):
    out = tmp_path / "res"
    r = CliRunner().invoke(cli, ["analyze", str(small_logs / "run one.csv"), "--gps",
                                 str(small_logs / "run one.nmea"), "--out", str(out), "--vehicle", "original"])
    assert r.exit_code == 0, r.output
    for f in ("summary.json", "windows.parquet", "series.parquet", "psd.parquet", "report.html",
              "stft_carbody_y.png", "spectrum_carbody_y.png", "time_history_carbody_y.png",
              "sperling_along_run.png", "sperling_vs_speed.png"):
        assert (out / f).stat().st_size > 0, f
    assert "dominant frequency" in r.stdout and "Sperling" in r.stdout
    s = json.loads((out / "summary.json").read_text())
    assert s["schema"] == "carsway.analyze/1"
    assert s["recording"]["metadata"]["vehicle"] == "original"


def test_json_goes_to_stdout_and_nothing_else(small_logs, tmp_path):
    r = CliRunner().invoke(cli, ["analyze", str(small_logs / "run one.csv"), "--out", str(tmp_path / "j"),
                                 "--json", "--no-figures"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    assert s["channels"]["carbody_y"]["sperling"]["n"] == 18
    assert not (tmp_path / "j" / "report.html").exists()


def test_report_rerenders_without_recomputing(small_logs, tmp_path):
    out = tmp_path / "rr"
    CliRunner().invoke(cli, ["analyze", str(small_logs / "run one.csv"), "--out", str(out), "--no-figures"])
    r = CliRunner().invoke(cli, ["report", str(out)])
    assert r.exit_code == 0, r.output
    assert (out / "report.html").exists() and (out / "stft_carbody_y.png").exists()


def _run(*args, cwd=None):
    return subprocess.run([CARSWAY, *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def test_subprocess_exit_codes(small_logs, tmp_path):
    # 2: usage (missing file is a click usage error)
    p = _run("analyze", str(tmp_path / "nope.csv"))
    assert p.returncode == 2 and "does not exist" in p.stderr
    # 1: bad data, one line, no traceback
    bad = tmp_path / "binary.csv"
    bad.write_bytes(b"\x00\x01\x02garbage\xff" * 100)
    p = _run("analyze", str(bad), "--out", str(tmp_path / "o1"))
    assert p.returncode == 1
    assert p.stderr.startswith("Error: ") and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    # 1: an output folder carsway did not create is not written into
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    p = _run("analyze", str(small_logs / "run one.csv"), "--out", str(mine))
    assert p.returncode == 1 and "--force" in p.stderr
    assert (mine / "notes.txt").read_text() == "keep me" and not (mine / "summary.json").exists()
    # 0: success
    p = _run("analyze", str(small_logs / "run one.csv"), "--gps", str(small_logs / "run one.nmea"),
             "--out", str(tmp_path / "ok"), "--no-figures")
    assert p.returncode == 0, p.stderr


def test_internal_errors_are_one_line_with_exit_70(monkeypatch, small_logs, tmp_path):
    import carsway.cli.analyze as mod

    def boom(*a, **k):
        raise TypeError("unexpected")

    monkeypatch.setattr(mod, "run_analysis", boom)
    r = CliRunner().invoke(cli, ["analyze", str(small_logs / "run one.csv"), "--out", str(tmp_path / "x")])
    assert r.exit_code == 70
    assert "Internal error: TypeError: unexpected" in r.stderr and "--debug" in r.stderr
    r = CliRunner().invoke(cli, ["--debug", "analyze", str(small_logs / "run one.csv"), "--out", str(tmp_path / "y")])
    assert isinstance(r.exception, TypeError)


def test_formats_lists_the_readers():
    r = CliRunner().invoke(cli, ["formats", "--json"])
    names = {f["name"] for f in json.loads(r.stdout)["formats"]}
    assert {"csv", "parquet", "nmea", "gpx", "sensorlogger", "phyphox"} <= names


def test_every_command_has_help():
    for name in cli.list_commands(None):
        r = CliRunner().invoke(cli, [name, "--help"])
        assert r.exit_code == 0 and "Usage:" in r.output, name
