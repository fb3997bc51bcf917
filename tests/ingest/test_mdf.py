"""MDF4 reader: real files written with asammdf and read back.

Expected values are the ones written (round trip), standard gravity 9.80665 m/s^2 (CGPM 1901)
for g, and 3.6 for km/h.
"""

from __future__ import annotations

import datetime as dt
import warnings

import numpy as np
import pandas as pd
import pytest

asammdf = pytest.importorskip("asammdf")
from asammdf import MDF, Signal  # noqa: E402

from carsway.errors import ChannelError, IngestError  # noqa: E402
from carsway.ingest import GpsLog, ReadOptions, detect_format, read_log  # noqa: E402
from carsway.ingest.mdf import read_mdf_log, sniff_mdf  # noqa: E402

FS = 200.0
START = dt.datetime(2026, 6, 1, 10, 0, 0, tzinfo=dt.timezone(dt.timedelta(hours=2)))  # 08:00 UTC


def _t(n=2000, fs=FS):
    return np.arange(n) / fs


def _save(path, groups, header=None, start=START):
    m = MDF(version="4.10")
    m.header.start_time = start
    for k, v in (header or {}).items():
        m.header._common_properties[k] = v
    for sigs in groups:
        m.append(sigs)
    m.save(path, overwrite=True)
    m.close()
    return path


def _read(path, quiet=True, **kw):
    with warnings.catch_warnings():
        if quiet:
            warnings.simplefilter("ignore")
        return read_log(path, options=ReadOptions(**kw) if kw else None)


def test_round_trip_units_start_time_and_metadata(tmp_path):
    t = _t()
    y = 0.3 * np.sin(2 * np.pi * 1.1 * t)
    z = 1.0 + 0.02 * np.sin(2 * np.pi * 5 * t)
    p = _save(tmp_path / "run.mf4", [[Signal(y, t, name="carbody_y", unit="m/s²"),
                                      Signal(z, t, name="carbody_z", unit="g")]],
              header={"vehicle": "CRH380A", "author": "test rig"})
    assert detect_format(p).name == "mdf"
    rec = _read(p, quiet=False)
    assert rec.fs_hz == FS and rec.n_samples == t.size
    np.testing.assert_array_equal(rec.channels["carbody_y"], y)  # copied, not resampled
    np.testing.assert_allclose(rec.channels["carbody_z"], z * 9.80665, rtol=1e-15)
    assert rec.start_time_utc == pd.Timestamp("2026-06-01T08:00:00Z")  # +02:00 header -> UTC
    assert rec.metadata["vehicle"] == "CRH380A" and rec.metadata["mdf_author"] == "test rig"
    assert not [q for q in rec.quality if q.kind == "units_assumed"]  # units came from the file


def test_names_from_comments_display_aliases_and_group_keys(tmp_path):
    t = _t()
    s1 = Signal(np.sin(t), t, name="CH1", unit="m/s^2", comment="Carbody lateral acceleration front")
    s2 = Signal(np.cos(t), t, name="AccY", unit="m/s^2")
    s3 = Signal(np.cos(2 * t), t, name="AccY", unit="m/s^2")  # same name in another group
    p = _save(tmp_path / "names.mf4", [[s1, s2], [s3]])
    rec = _read(p, channel_map={"group 0/AccY": "bogie_front_y", "group 1/AccY": "bogie_rear_y"})
    assert set(rec.channel_names) == {"carbody_front_y", "bogie_front_y", "bogie_rear_y"}
    np.testing.assert_allclose(rec.channels["carbody_front_y"], np.sin(t))
    np.testing.assert_allclose(rec.channels["bogie_rear_y"], np.cos(2 * t))
    assert any("from its comment" in h for h in rec.history)
    with pytest.raises(ChannelError, match="several channels"):
        _read(p, channel_map={"AccY": "bogie_front_y"})  # ambiguous bare name


def test_only_used_channels_are_read_and_never_to_dataframe(tmp_path, monkeypatch):
    t = _t()
    big = np.arange(300_000) / 1000.0
    p = _save(tmp_path / "many.mf4", [[Signal(np.sin(t), t, name="acc_y", unit="m/s^2"),
                                       Signal(t, t, name="Temperature", unit="°C")],
                                      [Signal(np.zeros(big.size), big, name="Strain", unit="µm/m")]])
    calls = []
    orig_get = MDF.get

    def spy(self, *a, **kw):
        calls.append((kw.get("group"), kw.get("index")))
        return orig_get(self, *a, **kw)

    def forbidden(self, *a, **kw):
        raise AssertionError("to_dataframe merges every time stamp; must not be used")

    monkeypatch.setattr(MDF, "get", spy)
    monkeypatch.setattr(MDF, "to_dataframe", forbidden)
    monkeypatch.setattr(MDF, "iter_to_dataframe", forbidden, raising=False)
    rec = _read(p)
    assert rec.channel_names == ["carbody_y"]
    assert calls == [(0, 1)]  # the acceleration only; not the temperature, not the 300k strain group


def test_groups_at_different_rates_and_gps_group(tmp_path):
    t = _t(4000)
    t2 = np.arange(2000) / 100.0
    tg = np.arange(20, dtype=float)
    p = _save(tmp_path / "rates.mf4", [
        [Signal(np.sin(2 * np.pi * t), t, name="acc_y", unit="m/s^2")],
        [Signal(0.5 * t2, t2, name="acc_z", unit="m/s^2")],
        [Signal(30 + tg * 1e-4, tg, name="Latitude", unit="deg"), Signal(114 + 0 * tg, tg, name="Longitude", unit="deg"),
         Signal(72 + 0 * tg, tg, name="Speed", unit="km/h")]])
    rec = _read(p)
    assert rec.fs_hz == FS
    z = rec.channels["carbody_z"]
    np.testing.assert_allclose(z[:-1], 0.5 * t[:-1], atol=1e-12)  # linear data: interpolation exact
    assert np.isnan(z[-1])  # beyond the slower group's last sample: not extrapolated
    assert any("interpolated onto" in q.message for q in rec.quality)
    assert len(rec.gps) == 20 and np.allclose(rec.gps.speed_mps, 20.0)  # 72 km/h from the unit
    np.testing.assert_allclose(rec.gps.time_s, tg)


def test_gps_only_file_is_a_gps_log(tmp_path):
    tg = np.arange(30, dtype=float)
    p = _save(tmp_path / "gps.mf4", [[Signal(30 + tg * 1e-4, tg, name="lat", unit="deg"),
                                      Signal(114 + 0 * tg, tg, name="lon", unit="deg")]])
    log = _read(p)
    assert isinstance(log, GpsLog) and len(log.track) == 30
    assert log.start_time_utc == pd.Timestamp("2026-06-01T08:00:00Z")


def test_invalidation_bits_become_nan(tmp_path):
    t = _t()
    inv = np.zeros(t.size, bool)
    inv[100:110] = True
    p = _save(tmp_path / "inv.mf4", [[Signal(np.sin(t), t, name="acc_y", unit="m/s^2", invalidation_bits=inv)]])
    rec = _read(p)
    assert rec.n_samples == t.size
    assert np.isnan(rec.channels["carbody_y"][100:110]).all()
    assert np.isfinite(np.delete(rec.channels["carbody_y"], np.arange(100, 110))).all()
    assert any(q.kind == "nan" for q in rec.quality)


def test_units_that_are_not_accelerations(tmp_path):
    t = _t()
    p = _save(tmp_path / "units.mf4", [[Signal(np.sin(t), t, name="acc_y", unit="m/s^2"),
                                        Signal(np.sin(t), t, name="acc_x", unit="deg/s")]])
    rec = _read(p)
    assert rec.channel_names == ["carbody_y"]  # acc_x [deg/s] left out, said
    assert any("deg/s" in q.message for q in rec.quality)
    with pytest.raises(IngestError, match="deg/s"):
        _read(p, channel_map={"acc_x": "carbody_x"})
    rec = _read(p, channel_map={"acc_x": "carbody_x"}, accel_unit="m/s^2")  # declared: used, noted
    assert "carbody_x" in rec.channel_names


def test_nothing_recognised_lists_names_and_units(tmp_path):
    t = _t()
    p = _save(tmp_path / "none.mf4", [[Signal(t, t, name="Pressure", unit="bar")]])
    with pytest.raises(ChannelError, match=r"Pressure \[bar\]"):
        _read(p)


@pytest.mark.parametrize("cut", [0.3, 0.7, 0.95])
def test_truncated_file_is_an_ingest_error(tmp_path, cut):
    t = _t(20_000)
    p = _save(tmp_path / "full.mf4", [[Signal(np.sin(t), t, name="acc_y", unit="m/s^2")]])
    data = p.read_bytes()
    q = tmp_path / "cut.mf4"
    q.write_bytes(data[: int(len(data) * cut)])
    with pytest.raises(IngestError):
        _read(q)


def test_garbage_after_the_magic_and_sniff(tmp_path):
    assert sniff_mdf(tmp_path, b"MDF     4.10    ") and sniff_mdf(tmp_path, b"UnFinMF 4.10")
    assert not sniff_mdf(tmp_path, b"time,acc_y\n")
    p = tmp_path / "bad.mf4"
    p.write_bytes(b"MDF     4.10    " + bytes(range(256)) * 40)
    with pytest.raises(IngestError, match="not a readable MDF"):
        read_mdf_log(p)


def test_a_failed_or_unfinalised_read_leaves_nothing_in_the_temporary_directory(tmp_path, monkeypatch):
    # asammdf copies an unfinalised MDF4 file ("UnFinMF", flags set) into the temporary folder
    # and, when the read fails, leaves the copy there: 51 "<hex>_bad.mf4" files had piled up
    # in /tmp from this suite's garbage-file test before the reader gave it a folder of its own.
    import tempfile

    system_tmp = tmp_path / "system-tmp"
    system_tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(system_tmp))
    bad = tmp_path / "bad.mf4"
    bad.write_bytes(b"MDF     4.10    " + bytes(range(256)) * 40)
    with pytest.raises(IngestError):
        read_mdf_log(bad)
    good = _save(tmp_path / "good.mf4", [[Signal(np.sin(_t()), _t(), name="acc_y", unit="m/s^2")]])
    data = bytearray(good.read_bytes())
    data[0:8] = b"UnFinMF "
    data[60:62] = (1).to_bytes(2, "little")  # IDBLOCK id_unfin_flags: the logger did not finalise
    unfin = tmp_path / "unfin.mf4"
    unfin.write_bytes(bytes(data))
    rec = _read(unfin)
    assert rec.channels
    assert list(system_tmp.iterdir()) == []
