"""Parquet reader: whole-file read, key-value metadata, GPS columns, streaming blocks."""

import json

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from carsway.ingest import GpsLog, ReadOptions, detect_format, open_log, read_log

T0_NS = pd.Timestamp("2024-05-01T10:00:00Z").value


def write_log(path, fs=1000.0, dur=20.0, gap=None, time="ts", gps=False, row_group=4096, meta=None):
    n = int(fs * dur)
    k = np.arange(n)
    if gap is not None:
        a, b = gap
        k = np.concatenate([k[: int(a * fs)], k[int(b * fs):]])
    rng = np.random.default_rng(0)
    cols = {}
    if time == "ts":
        cols["time"] = pa.array(T0_NS + (k * (1e9 / fs)).astype(np.int64), pa.timestamp("ns", tz="UTC"))
    elif time == "float":
        cols["time_s"] = k / fs
    for c in ("carbody_front_y", "carbody_front_z", "carbody_rear_y", "carbody_rear_z"):
        cols[c] = rng.standard_normal(k.size) * 0.3 + (9.81 if c.endswith("z") else 0.0)
    if gps:
        lat = np.full(k.size, np.nan)
        fix = (k % int(fs)) == 0
        lat[fix] = 50.0 + 1e-5 * k[fix] / fs
        cols["latitude"] = pa.array(lat, from_pandas=True)
        lon = np.where(fix, 6.0, np.nan)
        cols["longitude"] = pa.array(lon, from_pandas=True)
        cols["speed_kmh"] = pa.array(np.where(fix, 160.0, np.nan), from_pandas=True)
    table = pa.table(cols)
    md = {"vehicle": "original", "car": "3", "accel_unit": "m/s^2"} if meta is None else meta
    table = table.replace_schema_metadata({b"carsway": json.dumps(md).encode()})
    pq.write_table(table, path, row_group_size=row_group)
    return cols


def test_read_parquet_exact(tmp_path):
    p = tmp_path / "run.bin"  # detected by content, not suffix
    cols = write_log(p)
    assert detect_format(p).name == "parquet"
    rec = read_log(p)
    assert rec.fs_hz == 1000.0 and rec.n_samples == 20000
    assert rec.start_time_utc == pd.Timestamp("2024-05-01T10:00:00Z")
    assert np.array_equal(rec.channels["carbody_rear_z"], cols["carbody_rear_z"])  # not resampled
    assert rec.metadata["vehicle"] == "original" and rec.metadata["car"] == "3"
    assert not any(f.kind == "units_assumed" for f in rec.quality)  # unit from the metadata


def test_float_seconds_and_options_metadata_override(tmp_path, quiet):
    p = tmp_path / "f.parquet"
    write_log(p, time="float", meta={})
    rec = read_log(p, options=ReadOptions(accel_unit="m/s^2", metadata={"vehicle": "optimized"}))
    assert rec.fs_hz == 1000.0 and rec.start_time_utc is None
    assert rec.metadata["vehicle"] == "optimized"


def test_gps_columns_and_gps_only(tmp_path, quiet):
    p = tmp_path / "g.parquet"
    write_log(p, gps=True)
    rec = read_log(p)
    assert len(rec.gps) == 20 and rec.gps.speed_mps[0] == pytest.approx(160 / 3.6)
    only = tmp_path / "gps_only.parquet"
    pq.write_table(pa.table({"time_s": np.arange(30.0), "lat": 50 + 1e-4 * np.arange(30),
                             "lon": np.full(30, 6.0)}), only)
    log = read_log(only)
    assert isinstance(log, GpsLog) and len(log.track) == 30


def test_blocks_equal_whole_read_with_gap(tmp_path, quiet):
    p = tmp_path / "gap.parquet"
    write_log(p, dur=30.0, gap=(12.0, 13.5), row_group=3000)
    whole = read_log(p)
    src = open_log(p)
    blocks = list(src.blocks(5.0))
    assert [b.n_samples for b in blocks] == [5000] * 6
    assert blocks[2].time_offset_s == pytest.approx(10.0)
    for name in whole.channel_names:
        cat = np.concatenate([b.channels[name] for b in blocks])
        assert np.array_equal(cat, whole.channels[name], equal_nan=True)
    gaps = [f for f in src.quality if f.kind == "gap"]
    assert len(gaps) == 1 and gaps[0].start_s == pytest.approx(11.999) and gaps[0].end_s == pytest.approx(13.5)
    assert any(f.kind == "gap" for f in blocks[2].quality)


def test_streaming_reads_in_batches(tmp_path, quiet, monkeypatch):
    """blocks() must not call the whole-file read (it would load everything)."""
    import carsway.ingest.parquet as mod

    p = tmp_path / "s.parquet"
    write_log(p, dur=10.0)
    monkeypatch.setattr(mod, "BATCH_ROWS", 1000)
    def whole_read(*a, **k):
        raise AssertionError("the whole-file read was called")

    monkeypatch.setattr(mod, "read_parquet_log", whole_read)
    src = open_log(p)
    sizes = [b.n_samples for b in src.blocks(2.0)]
    assert sizes == [2000] * 5


def test_metadata_that_is_not_json_is_ignored_with_a_warning_naming_the_file(tmp_path):
    from carsway.errors import DataQualityWarning

    p = tmp_path / "bad-meta.parquet"
    cols = write_log(p, dur=2.0)
    table = pq.read_table(p).replace_schema_metadata({b"carsway": b"{vehicle: original"})
    pq.write_table(table, p)
    with pytest.warns(DataQualityWarning, match=r"bad-meta\.parquet: the Parquet key-value metadata 'carsway' is not JSON"):
        rec = read_log(p, options=ReadOptions(accel_unit="m/s^2"))
    assert np.array_equal(rec.channels["carbody_front_y"], cols["carbody_front_y"])
    assert "vehicle" not in rec.metadata
