"""NMEA 0183 reader: the real phone log, talkers, checksums, dates and midnight roll-over."""

import numpy as np
import pandas as pd
import pytest

from carsway.errors import DataQualityWarning
from carsway.ingest import GpsLog, detect_format, read_log
from carsway.units import KNOT_MPS

from ingest_helpers import DATA, nmea

REAL = DATA / "pyridy-phone-nmea" / "phone-stationary.nmea"


def test_real_phone_log():
    assert detect_format(REAL).name == "nmea"
    log = read_log(REAL)
    assert isinstance(log, GpsLog)
    tr = log.track
    # counts from shared/reference/data-formats.md 1.3 (computed on this extract): 49 RMC with a fix,
    # 47 with speed 0.0 and 2 with an empty speed field; the 91 no-fix RMC sentences have no time
    assert len(tr) == 49 and int((tr.fix_quality > 0).sum()) == 49
    assert int((tr.speed_mps == 0).sum()) == 47 and int(np.isnan(tr.speed_mps).sum()) == 2
    # first fix: $GNRMC,123627.00,A,5046.853916,N,00604.064341,E,,,201021 -> 2021-10-20 12:36:27 UTC
    assert log.start_time_utc == pd.Timestamp("2021-10-20T12:36:27Z")
    assert tr.latitude_deg[0] == pytest.approx(50 + 46.853916 / 60, abs=1e-9)
    assert tr.longitude_deg[0] == pytest.approx(6 + 4.064341 / 60, abs=1e-9)
    assert np.all(np.diff(tr.time_s) == 1.0)
    assert any(f.kind == "gps_no_fix" for f in log.quality)


def _fix(hhmmss, lat="4807.038", lon="01131.000", date="230394", knots="022.4", talker="GP"):
    return [nmea(f"{talker}RMC,{hhmmss},A,{lat},N,{lon},E,{knots},084.4,{date},003.1,W"),
            nmea(f"{talker}GGA,{hhmmss},{lat},N,{lon},E,1,08,0.9,545.4,M,46.9,M,,")]


def test_talkers_deduplicated_and_rmc_speed_in_knots(tmp_path):
    lines = _fix("120000.00", talker="GP") + _fix("120000.00", talker="GN", knots="022.5")
    lines += _fix("120001.00", talker="GN") + [nmea("GNVTG,084.4,T,,M,022.4,N,041.5,K,A")]
    p = tmp_path / "mixed.log"
    p.write_text("\n".join(lines) + "\n")
    log = read_log(p)
    assert len(log.track) == 2
    # GN preferred over GP in the same epoch; RMC speed 22.5 kn (NMEA 0183 RMC speed is in knots)
    assert log.track.speed_mps[0] == pytest.approx(22.5 * KNOT_MPS)
    assert log.start_time_utc == pd.Timestamp("1994-03-23T12:00:00Z")


def test_midnight_rollover_in_gga_only_stretch(tmp_path):
    lines = _fix("235958.00", date="311224")
    for t in ("235959.00", "000000.00", "000001.00"):
        lines.append(nmea(f"GPGGA,{t},4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"))
    p = tmp_path / "midnight.nmea"
    p.write_text("\n".join(lines) + "\n")
    log = read_log(p)
    assert log.start_time_utc == pd.Timestamp("2024-12-31T23:59:58Z")
    assert log.track.time_s.tolist() == [0.0, 1.0, 2.0, 3.0]


def test_no_rmc_means_no_absolute_time(tmp_path):
    p = tmp_path / "gga.nmea"
    p.write_text("\n".join(nmea(f"GPGGA,1200{s:02d}.00,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,")
                           for s in range(5)) + "\n")
    with pytest.warns(DataQualityWarning, match="no RMC sentence carries a date"):
        log = read_log(p)
    assert log.start_time_utc is None and len(log.track) == 5


def test_some_bad_checksums_are_counted(tmp_path):
    lines = []
    for s in range(10):
        lines += _fix(f"1200{s:02d}.00")
    lines[3] = lines[3][:-2] + ("00" if lines[3][-2:] != "00" else "11")
    p = tmp_path / "bad1.nmea"
    p.write_text("\n".join(lines) + "\n")
    with pytest.warns(DataQualityWarning, match="1 sentence.*bad checksum.*line 4"):
        log = read_log(p)
    assert any(f.kind == "checksum" and f.count == 1 for f in log.quality)
    assert len(log.track) == 10
