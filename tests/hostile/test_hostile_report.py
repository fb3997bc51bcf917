"""Unicode and control characters in metadata end up escaped in the HTML report; paths with spaces."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from carsway.cli.main import cli
from carsway.synth import RunSpec, synthetic_run, write_csv_log

NASTY = 'Zug <script>alert("x")</script> & \x07bell \x1b[31m \u202eevil\u202c 中文 😀 «guillemets» "q"'


@pytest.fixture(scope="module")
def run():
    return synthetic_run(RunSpec(duration_s=20.0, fs_hz=200.0, channels=("carbody_y", "carbody_z")))


def _html_is_safe(html: str):
    assert "<script>alert" not in html and "&lt;script&gt;alert(&quot;x&quot;)&lt;/script&gt;" in html
    for raw in ("\x07", "\x1b", "\u202e", "\u202c"):
        assert raw not in html, repr(raw)  # control and bidi characters never raw in the page
    assert "\\x07bell" in html and "\\u202eevil" in html  # ... but visible, not dropped
    assert "中文 😀 «guillemets»" in html  # ordinary Unicode kept as it is
    assert html.count("<script") == 0


def test_metadata_from_a_log_comment_is_escaped(tmp_path, run):
    p = write_csv_log(run, tmp_path / "run.csv")
    text = p.read_text()
    p.write_text(f"# vehicle: {NASTY}\n# car: 3 <b>\n" + text, encoding="utf-8")
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["analyze", str(p), "--out", str(out)])
    assert r.exit_code == 0, r.output
    html = (out / "report.html").read_text(encoding="utf-8")
    _html_is_safe(html)
    assert "3 &lt;b&gt;" in html
    md = json.loads((out / "summary.json").read_text(encoding="utf-8"))["recording"]["metadata"]
    assert md["vehicle"] == NASTY  # the data keep the exact text; only the page escapes it


def test_metadata_from_the_command_line_and_a_tdms_file_is_escaped(tmp_path, run):
    pytest.importorskip("nptdms")
    sys.path.insert(0, str(Path(__file__).parents[1] / "ingest"))
    from daq_helpers import write_tdms

    p = write_tdms(run, tmp_path / "run.tdms", root={"vehicle": NASTY, "name": "<i>run</i>\x00x"})
    out = tmp_path / "out tdms"
    r = CliRunner().invoke(cli, ["analyze", str(p), "--out", str(out), "--car", "<img src=x onerror=1>\x07"])
    assert r.exit_code == 0, r.output
    html = (out / "report.html").read_text(encoding="utf-8")
    _html_is_safe(html)
    assert "<img src=x" not in html
    assert "&lt;img src=x onerror=1&gt;\\x07" in html


def test_paths_with_spaces_and_unicode_real_subprocess(tmp_path, run):
    d = tmp_path / "my logs ä ö" / "day 1 <am>"
    d.mkdir(parents=True)
    p = write_csv_log(run, d / "run 1 & 2.csv")
    out = tmp_path / "out folder ü" / "the result"
    proc = subprocess.run([sys.executable, "-m", "carsway.cli.main", "analyze", str(p), "--out", str(out),
                           "--comfort", "sperling,iso2631"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert (out / "report.html").exists() and (out / "summary.json").exists()
    s = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert s["recording"]["source"] == str(p)
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "day 1 &lt;am&gt;" in html and "run 1 &amp; 2.csv" in html


def test_mdf_path_with_spaces(tmp_path, run):
    pytest.importorskip("asammdf")
    sys.path.insert(0, str(Path(__file__).parents[1] / "ingest"))
    from daq_helpers import write_mdf

    (tmp_path / "a folder with spaces").mkdir()
    p = write_mdf(run, tmp_path / "a folder with spaces" / "run 1.mf4")
    proc = subprocess.run([sys.executable, "-m", "carsway.cli.main", "analyze", str(p), "--no-figures",
                           "--out", str(tmp_path / "out put")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "out put" / "windows.parquet").exists()
