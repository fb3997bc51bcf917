"""``carsway diagnose`` on bad input: a clear message, a partial diagnosis, exit code 3."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from click.testing import CliRunner

from diagnose_helpers import gaussian_signal, lorentz

from carsway.cli.main import cli
from carsway.recording import GpsTrack, Recording
from carsway.synth import write_csv_log, write_nmea

REPO = Path(__file__).resolve().parents[2]


def _log(tmp_path, channels=("carbody_front_y", "bogie_front_y"), duration_s=600.0, speed_kmh=160.0, gps=True):
    fs = 50.0
    n = int(duration_s * fs)
    rng = np.random.default_rng(9)
    chans = {c: gaussian_signal(lorentz(1.0, 0.4, 0.01), n, fs, rng) for c in channels}
    rec = Recording(fs_hz=fs, channels=chans, start_time_utc=pd.Timestamp("2026-06-01T08:00:00Z"))
    path = write_csv_log(rec, tmp_path / "accel.csv")
    gps_path = None
    if gps:
        t = np.arange(0.0, duration_s, 1.0)
        v = np.full(len(t), speed_kmh / 3.6)
        track = GpsTrack(t, 30.0 + np.cumsum(v) / 111_000, np.full(len(t), 114.0), v, np.ones(len(t), int))
        gps_path = write_nmea(track, rec.start_time_utc, tmp_path / "gps.nmea")
    return path, gps_path


def _run(args):
    return CliRunner().invoke(cli, ["diagnose", *map(str, args)], catch_exceptions=False)


def test_recording_without_speed_is_a_partial_diagnosis(tmp_path):
    log, _ = _log(tmp_path, gps=False)
    r = _run([log, "--vehicle", "original", "--out", tmp_path / "out"])
    assert r.exit_code == 3, r.output
    assert "no speed" in r.output and "--gps" in r.output
    d = json.loads((tmp_path / "out" / "diagnosis.json").read_text())
    assert d["schema"] == "carsway.diagnose/1" and d["outcome"] == "not_diagnosed" and d["partial"]


def test_channels_the_vehicle_cannot_reproduce(tmp_path):
    log, gps = _log(tmp_path, channels=("carbody_z",))
    r = _run([log, "--gps", gps, "--vehicle", "original", "--out", tmp_path / "out"])
    assert r.exit_code == 3, r.output
    assert "does not match the recorded channels" in r.output and "carbody_z" in r.output


def test_recording_too_short_for_every_speed_bin(tmp_path):
    log, gps = _log(tmp_path, duration_s=60.0)
    r = _run([log, "--gps", gps, "--vehicle", "original", "--out", tmp_path / "out"])
    assert r.exit_code == 3, r.output
    assert "150-170 km/h: only" in r.output and "needs at least" in r.output


def test_unknown_vehicle_file_is_an_error(tmp_path):
    log, gps = _log(tmp_path, duration_s=60.0)
    r = CliRunner().invoke(cli, ["diagnose", str(log), "--gps", str(gps), "--vehicle", str(tmp_path / "nope.toml"),
                                 "--out", str(tmp_path / "out")])
    assert r.exit_code == 1 and "not found" in r.output


def test_real_subprocess_exit_code(tmp_path):
    log, _ = _log(tmp_path, gps=False, duration_s=120.0)
    p = subprocess.run([sys.executable, "-m", "carsway.cli.main", "diagnose", str(log), "--vehicle", "original",
                        "--out", str(tmp_path / "o"), "--no-figures"], capture_output=True, text=True, cwd=REPO)
    assert p.returncode == 3, p.stderr
    assert "not diagnosed" in p.stdout


def test_overlay_seconds_shorter_than_the_settling_is_a_usage_error(tmp_path):
    log, gps = _log(tmp_path, duration_s=60.0)
    r = CliRunner().invoke(cli, ["diagnose", str(log), "--gps", str(gps), "--vehicle", "original",
                                 "--overlay-seconds", "5", "--out", str(tmp_path / "out")])
    assert r.exit_code == 2 and "--overlay-seconds" in r.output and "Traceback" not in r.output, r.output
    assert not (tmp_path / "out").exists()
