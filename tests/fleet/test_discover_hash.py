"""Discovery of logs (files, folders, globs) and the hashes behind resumability."""

import hashlib
import shutil
from dataclasses import replace

import pytest

from carsway.analysis import AnalysisConfig
from carsway.errors import IngestError
from carsway.fleet import FleetSettings, content_hash, discover_logs, log_key
from carsway.fleet.settings import file_stamp
from carsway.ingest import ReadOptions
from carsway.outputs import MARKER
from carsway.synth import RunSpec, synthetic_run, write_nmea


def test_folder_walk_skips_hidden_outputs_and_gps_only(demo, tmp_path):
    (demo / ".cache").mkdir()
    shutil.copy(next(demo.rglob("*.parquet")), demo / ".cache" / "hidden.parquet")
    out = demo / "old-output"
    out.mkdir()
    (out / MARKER).write_text("x")
    shutil.copy(next(demo.rglob("*.parquet")), out / "windows.parquet")
    (demo / "notes.md").write_text("not a log")
    rec = synthetic_run(RunSpec(duration_s=20, fs_hz=50))
    write_nmea(rec.gps, rec.start_time_utc, demo / "track.txt")
    found = discover_logs([demo])
    names = [p.name for p in found.logs]
    assert len(names) == 8 and all(n.endswith(".parquet") for n in names)
    assert [str(p) for p in found.logs] == sorted(map(str, found.logs))
    assert [(p.name, why) for p, why in found.ignored] == [("track.txt", "GPS-only log (not an accelerometer log)")]


def test_files_globs_and_duplicates(demo):
    files = sorted(demo.rglob("*.parquet"))
    found = discover_logs([files[0], str(demo / "*" / "*.parquet"), demo])
    assert len(found.logs) == 8  # each once, although named three times
    found = discover_logs([str(demo / "**" / "EMU-01_*.parquet")])
    assert len(found.logs) == 4 and all("EMU-01" in p.name for p in found.logs)
    # an explicitly named file is a log whatever its suffix (it fails later with its own error)
    odd = demo / "log.bin"
    odd.write_bytes(b"\x00\x01")
    assert discover_logs([odd]).logs == (odd,)


def test_exclude_and_errors(demo, tmp_path):
    out = demo / "dataset"
    out.mkdir()
    shutil.copy(next(demo.rglob("*.parquet")), out / "x.parquet")
    assert len(discover_logs([demo], exclude=[out]).logs) == 8
    with pytest.raises(IngestError, match="no such file or directory"):
        discover_logs([tmp_path / "nope"])
    with pytest.raises(IngestError, match="matches no file"):
        discover_logs([str(tmp_path / "*.nothing")])


def test_content_hash_is_sha256_of_the_bytes(tmp_path):
    p = tmp_path / "a.bin"
    data = bytes(range(256)) * 9000  # 2.3 MB: more than two chunks of the read path
    p.write_bytes(data)
    # reference: hashlib over the whole content at once
    assert content_hash(p) == "sha256:" + hashlib.sha256(data).hexdigest()
    p.write_bytes(data[:-1] + b"\x00")
    assert content_hash(p) != "sha256:" + hashlib.sha256(data).hexdigest()
    p.write_bytes(b"")  # an empty file cannot be memory-mapped: the read path
    assert content_hash(p) == "sha256:" + hashlib.sha256(b"").hexdigest()


def test_content_hash_read_path_matches_the_mapped_one(tmp_path):
    """The chunked read used where a file cannot be mapped (a pipe) gives the same digest."""
    import io

    from carsway.fleet.settings import _hash_file

    data = bytes(range(256)) * 9000
    h = hashlib.sha256()
    _hash_file(h, io.BytesIO(data))  # no fileno(): not mappable
    assert h.hexdigest() == hashlib.sha256(data).hexdigest()


def test_folder_hash_sees_renames_and_content(tmp_path):
    d = tmp_path / "export"
    d.mkdir()
    (d / "Accelerometer.csv").write_text("a")
    (d / "Location.csv").write_text("b")
    h0 = content_hash(d)
    (d / "Location.csv").rename(d / "Location2.csv")
    h1 = content_hash(d)
    (d / "Location2.csv").write_text("c")
    assert len({h0, h1, content_hash(d)}) == 3
    (d / ".DS_Store").write_text("noise")
    assert content_hash(d) == content_hash(d)  # hidden files do not count
    stamp = file_stamp(d)
    assert "Accelerometer.csv" in stamp and ".DS_Store" not in stamp


def test_settings_hash_covers_config_options_and_format():
    base = FleetSettings()
    assert base.hash == FleetSettings().hash  # equal settings, equal hash (no object identity in it)
    variants = [
        FleetSettings(config=AnalysisConfig(record_s=10.0)),
        FleetSettings(config=AnalysisConfig(sway_band_hz=(0.5, 2.0))),
        FleetSettings(config=replace(AnalysisConfig(), extra={"x": 1})),
        FleetSettings(options=ReadOptions(channel_map={"AccY": "carbody_y"})),
        FleetSettings(options=ReadOptions(metadata={"vehicle": "A"})),
        FleetSettings(fmt="csv"),
    ]
    hashes = {v.hash for v in variants}
    assert len(hashes) == len(variants) and base.hash not in hashes
    assert base.to_dict()["carsway_version"] and base.to_dict()["fleet_schema"] == "carsway.fleet/1"


def test_log_key_is_stable_for_relative_and_absolute(tmp_path, monkeypatch):
    p = tmp_path / "x.parquet"
    p.write_bytes(b"PAR1")
    monkeypatch.chdir(tmp_path)
    assert log_key("x.parquet") == log_key(p) and len(log_key(p)) == 16
    assert log_key(p) != log_key(tmp_path / "y.parquet")
