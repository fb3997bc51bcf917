"""Shared ingest helpers: column recognition, units, time parsing, the uniform grid, mapping files."""


import numpy as np
import pandas as pd
import pytest

from carsway.errors import ChannelError, DataQualityWarning, IngestError
from carsway.ingest import ReadOptions
from carsway.ingest.columns import (
    load_mapping, options_with_mapping, plan_columns, recognise_channel, resolve_accel_units,
    speed_to_mps, split_unit,
)
from carsway.ingest.timebase import parse_time, uniformize
from carsway.units import STANDARD_GRAVITY_MPS2


@pytest.mark.parametrize("name,channel", [
    ("acc_y", "carbody_y"), ("AccY", "carbody_y"), ("ay", "carbody_y"), ("lateral", "carbody_y"),
    ("y", "carbody_y"), ("Acceleration z (m/s^2)", "carbody_z"), ("gFx", "carbody_x"),
    ("accel_front_y", "carbody_front_y"), ("bogie_rear_y", "bogie_rear_y"),
    ("Linear Acceleration x (m/s^2)", "carbody_x"), ("vertical", "carbody_z"),
])
def test_recognise_common_names(name, channel):
    assert recognise_channel(name)[0] == channel


@pytest.mark.parametrize("name", ["lat", "latitude", "gyro_x", "mag_y", "speed", "temperature",
                                  "Absolute acceleration (m/s^2)", "pos_x", "seconds_elapsed"])
def test_not_acceleration(name):
    assert recognise_channel(name) is None


def test_split_unit_from_headers():
    assert split_unit("acc_y [g]") == ("acc_y", "g")
    assert split_unit("Acceleration y (m/s^2)") == ("Acceleration y", "m/s^2")
    assert split_unit("speed (km/h)") == ("speed", "km/h")
    assert split_unit("Time (s)") == ("Time", "s")
    assert split_unit("weird (foo)") == ("weird (foo)", None)


def test_plan_assumed_mapping_warns_and_explicit_map_does_not():
    plan = plan_columns(["t", "AccY", "AccZ", "lat", "lon", "speed (km/h)"])
    assert plan.time == "t"
    assert [c.channel for c in plan.channels] == ["carbody_y", "carbody_z"]
    assert plan.gps == {"latitude": "lat", "longitude": "lon", "speed": "speed (km/h)"}
    assert plan.units["speed"] == "km/h" and plan.assumed
    explicit = plan_columns(["t", "AccY"], ReadOptions(channel_map={"AccY": "-carbody_front_y"}))
    assert explicit.channels[0].channel == "carbody_front_y" and explicit.channels[0].sign == -1.0
    assert not explicit.assumed


def test_plan_rejects_bad_maps():
    with pytest.raises(ChannelError, match="not in the file"):
        plan_columns(["t", "a"], ReadOptions(channel_map={"b": "carbody_y"}))
    with pytest.raises(ChannelError, match="neither a canonical"):
        plan_columns(["t", "a"], ReadOptions(channel_map={"a": "lateral_thing"}))
    with pytest.raises(ChannelError, match="both map to carbody_y"):
        plan_columns(["t", "ay", "acc_y"])


def test_units_inferred_from_gravity_with_warning():
    z_g = 1.0 + 0.01 * np.sin(np.linspace(0, 50, 5000))
    y_g = 0.02 * np.sin(np.linspace(0, 30, 5000))
    with pytest.warns(DataQualityWarning, match="assumed g because"):
        f, finds = resolve_accel_units({"carbody_y": y_g, "carbody_z": z_g}, {}, None, "x.csv")
    # standard gravity 9.80665 m/s^2 (CGPM 1901)
    assert f["carbody_z"] == STANDARD_GRAVITY_MPS2 and finds[0].kind == "units_assumed"
    with pytest.warns(DataQualityWarning, match=r"assumed m/s\^2"):
        f, _ = resolve_accel_units({"carbody_z": z_g * 9.81}, {}, None)
    assert f["carbody_z"] == 1.0


def test_units_ambiguous_refused_and_contradiction_refused():
    y = 0.05 * np.sin(np.linspace(0, 30, 5000))
    with pytest.raises(IngestError, match="cannot tell g from m/s"):
        resolve_accel_units({"carbody_y": y}, {}, None, "x.csv")
    with pytest.raises(IngestError, match="declared in g but its median is 9.8"):
        resolve_accel_units({"carbody_z": np.full(100, 9.81)}, {"carbody_z": "g"}, None, "x.csv")


def test_speed_unit_inferred_from_positions():
    v_true = np.full(20, 30.0)  # m/s
    with pytest.warns(DataQualityWarning, match="km/h because it matches"):
        sp, _ = speed_to_mps(v_true * 3.6, None, "g.csv", reference_mps=v_true + 0.3)
    assert sp == pytest.approx(v_true)
    with pytest.raises(IngestError, match="speed unit is not declared"):
        speed_to_mps(np.full(5, 20.0), None, "g.csv")


@pytest.mark.parametrize("first,unit", [(1.7e9, "s"), (1.7e12, "ms"), (1.7e15, "us"), (1.7e18, "ns")])
def test_epoch_unit_by_magnitude(first, unit):
    scale = {"s": 1, "ms": 1e3, "us": 1e6, "ns": 1e9}[unit]
    if unit == "s":
        raw = first + np.arange(100) / 100.0
    else:
        raw = np.int64(first) + (np.arange(100) * scale / 100).astype(np.int64)
    ax = parse_time(raw)
    assert ax.start_time_utc is not None
    assert ax.start_time_utc.year == pd.Timestamp(int(first * 1e9 / scale), unit="ns").year
    assert ax.time_s[1] == pytest.approx(0.01)


def test_relative_time_without_unit_warns():
    with pytest.warns(DataQualityWarning, match="has no unit; taken as seconds"):
        ax = parse_time(np.arange(10) * 0.01)
    assert ax.start_time_utc is None


def test_iso_times_aware_and_naive():
    ax = parse_time(np.array(["2024-05-01T10:00:00+02:00", "2024-05-01T10:00:00.5+02:00"], object))
    assert ax.start_time_utc == pd.Timestamp("2024-05-01T08:00:00Z") and ax.time_s[1] == 0.5
    with pytest.warns(DataQualityWarning, match="no time zone; assumed UTC"):
        ax = parse_time(np.array(["2024-05-01 10:00:00", "2024-05-01 10:00:01"], object))
    assert ax.start_time_utc == pd.Timestamp("2024-05-01T10:00:00Z")


def test_ns_epoch_keeps_nanoseconds():
    # pandas 3 infers us resolution by default; an explicit ns path must keep 1 ns steps
    raw = np.int64(1_714_557_600_123_456_789) + np.arange(3, dtype=np.int64)
    ax = parse_time(raw, "ns")
    assert ax.start_time_utc.value == 1_714_557_600_123_456_789
    assert ax.time_s[2] == pytest.approx(2e-9, abs=1e-12)


def test_uniform_input_is_copied_exactly(quiet):
    t = np.arange(1000) / 500.0
    y = np.random.default_rng(1).standard_normal(1000)
    res = uniformize(t, {"carbody_y": y})
    assert res.fs_hz == 500.0
    assert res.channels["carbody_y"] is y or np.array_equal(res.channels["carbody_y"], y)
    assert "not resampled" in " ".join(res.history)


def test_rate_from_median_not_mean_and_gap_is_nan(quiet):
    # 100 Hz with a 20 s hole: the mean step would give ~33 Hz
    t = np.concatenate([np.arange(1000) / 100.0, 30.0 + np.arange(1000) / 100.0])
    y = np.sin(t)
    res = uniformize(t, {"carbody_y": y})
    assert res.fs_hz == 100.0
    ch = res.channels["carbody_y"]
    assert ch.size == 4000 and np.isnan(ch[1000:3000]).all() and np.isfinite(ch[:1000]).all()
    gaps = [f for f in res.findings if f.kind == "gap"]
    assert len(gaps) == 1 and gaps[0].start_s == pytest.approx(9.99) and gaps[0].end_s == pytest.approx(30.0)
    # kept samples are exact copies
    assert np.array_equal(ch[3000:], y[1000:])


def test_irregular_is_interpolated_and_documented(quiet):
    rng = np.random.default_rng(2)
    t = np.cumsum(rng.uniform(0.006, 0.014, 3000))
    y = np.sin(2 * np.pi * 1.0 * t)
    res = uniformize(t, {"carbody_y": y})
    assert res.fs_hz == 100.0  # median step 10 ms
    grid_t = res.first_s + np.arange(res.channels["carbody_y"].size) / res.fs_hz
    # a 1 Hz sine survives linear interpolation at 100 Hz to within (2 pi f dt)^2 / 8 = 5e-4
    assert np.nanmax(np.abs(res.channels["carbody_y"] - np.sin(2 * np.pi * grid_t))) < 1e-3
    assert "linearly interpolated" in " ".join(res.history)


def test_downsampling_is_antialiased(quiet):
    fs = 1000.0
    t = np.arange(20000) / fs + np.random.default_rng(3).uniform(-3e-4, 3e-4, 20000)
    t.sort()
    y = np.sin(2 * np.pi * 1.0 * t) + np.sin(2 * np.pi * 180.0 * t)
    res = uniformize(t, {"carbody_y": y}, fs_hz=100.0)
    out = res.channels["carbody_y"]
    tg = res.first_s + np.arange(out.size) / 100.0
    # 180 Hz would alias to 20 Hz at 100 Hz; after the 40 Hz low-pass it must be gone
    resid = out[200:-200] - np.sin(2 * np.pi * tg[200:-200])
    # naive picking of every 10th sample keeps the full 180 Hz tone as a 20 Hz alias (amplitude ~1)
    naive = y[::10][20:-20] - np.sin(2 * np.pi * t[::10][20:-20])
    assert np.max(np.abs(naive)) > 0.5
    # what is left is the interpolation error of the jittered 180 Hz tone that falls below 40 Hz
    assert np.max(np.abs(resid)) < 0.08
    assert "anti-aliased" in " ".join(res.history)


def test_sample_and_hold_reported(quiet):
    t = np.arange(4000) / 200.0
    y = np.repeat(np.sin(np.arange(1000)), 4)  # every value held for 4 samples
    res = uniformize(t, {"carbody_y": y})
    f = [x for x in res.findings if x.kind == "duplicate_samples"]
    assert f and "75%" in f[0].message


def test_clipping_reported(quiet):
    t = np.arange(2000) / 100.0
    y = np.clip(3.0 * np.sin(2 * np.pi * 0.5 * t), -2.0, 2.0)
    res = uniformize(t, {"carbody_y": y})
    assert any(f.kind == "clipping" and "maximum 2" in f.message for f in res.findings)


def test_low_rate_reported():
    t = np.arange(400) / 20.0
    with pytest.warns(DataQualityWarning, match="below 80 Hz"):
        res = uniformize(t, {"carbody_y": np.sin(t)})
    assert res.fs_hz == 20.0
    assert any(f.kind == "sample_rate" and f.severity == "warning" for f in res.findings)


def test_mapping_toml(tmp_path):
    p = tmp_path / "mapping.toml"
    p.write_text('[channels]\n"AccY" = "carbody_y"\n[units]\naccel = "g"\nspeed = "km/h"\n'
                 '[time]\ncolumn = "Zeit"\nunit = "ms"\n[metadata]\nvehicle = "original"\n')
    kw = load_mapping(p)
    assert kw == {"channel_map": {"AccY": "carbody_y"}, "accel_unit": "g", "speed_unit": "km/h",
                  "time_column": "Zeit", "time_unit": "ms", "metadata": {"vehicle": "original"}}
    opts = options_with_mapping(p, ReadOptions(accel_unit="m/s^2", metadata={"car": "3"}))
    assert opts.accel_unit == "m/s^2"  # explicit option wins
    assert opts.metadata == {"vehicle": "original", "car": "3"} and opts.time_unit == "ms"
    p.write_text('[unit]\naccel = "g"\n')
    with pytest.raises(IngestError, match=r"unknown section \[unit\]"):
        load_mapping(p)
    p.write_text('[units]\naccel = "furlong"\n')
    with pytest.raises(IngestError, match="use 'g' or 'm/s"):
        load_mapping(p)
