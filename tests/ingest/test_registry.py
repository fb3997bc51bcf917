"""The reader registry: every built-in format is listed, detection is by content, sniffers never raise."""

import pytest

from carsway.ingest import detect_format, get_reader, readers
from carsway.ingest.registry import SNIFF_BYTES, _MISSING

from ingest_helpers import nmea, write_csv

BUILTIN = {"csv", "parquet", "nmea", "gpx", "sensorlogger", "phyphox"}


def test_all_builtin_readers_listed():
    names = {r.name for r in readers()}
    assert BUILTIN <= names and not _MISSING
    assert get_reader("parquet").open is not None  # the streaming reader


def test_formats_command_lists_them():
    from click.testing import CliRunner

    from carsway.cli.formats import formats

    res = CliRunner().invoke(formats, ["--json"])
    assert res.exit_code == 0
    import json

    listed = {r["name"] for r in json.loads(res.stdout)["formats"]}
    assert BUILTIN <= listed


def test_detection_by_content_not_suffix(tmp_path):
    n = tmp_path / "gps.txt"
    n.write_text("\n".join(nmea(f"GPGGA,1200{s:02d}.00,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,")
                           for s in range(3)) + "\n")
    assert detect_format(n).name == "nmea"
    c = write_csv(tmp_path / "data.log", ["t", "ay"], [(i / 10, 0.1) for i in range(20)])
    assert detect_format(c).name == "csv"
    g = tmp_path / "track.xml"
    g.write_text('<?xml version="1.0"?><gpx version="1.1"></gpx>')
    assert detect_format(g).name == "gpx"
    s = tmp_path / "Accelerometer.csv"
    s.write_text("time,seconds_elapsed,z,y,x\n1714557600000000000,0.0,1,2,3\n")
    assert detect_format(s).name == "sensorlogger"
    p = tmp_path / "Raw Data.csv"
    p.write_text('"Time (s)","Acceleration x (m/s^2)"\n0.0,1.0\n')
    assert detect_format(p).name == "phyphox"


@pytest.mark.parametrize("head", [b"", b"\x00" * 100, b"PK\x03\x04garbage", b"PAR1", b"$", b"<gpx",
                                  bytes(range(256)), "é,ü\n1,2".encode("latin-1"), b"a" * SNIFF_BYTES])
def test_sniffers_never_raise(tmp_path, head):
    p = tmp_path / "x.bin"
    p.write_bytes(head)
    for r in readers():
        assert r.sniff(p, head) in (True, False)
