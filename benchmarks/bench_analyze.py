"""Benchmark `carsway analyze` against a floor measured in the same run.

Issue 2 targets:
  * a 1-hour log of 4 channels at 1 kHz with 1 Hz GPS, as CSV and as Parquet: wall time and peak
    memory of `carsway analyze`, next to a floor = reading the same file with pyarrow plus one rfft
    pass over every sample; target within 2x of the floor for Parquet;
  * an 8-hour Parquet log analysed with peak memory under 1.5 GB.

Each measurement runs in a fresh subprocess (peak RSS from getrusage of the child); best of N.

    .venv/bin/python benchmarks/bench_analyze.py [--hours-long 8] [--repeat 3] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

FS = 1000.0
CHANNELS = ("carbody_front_y", "carbody_front_z", "carbody_rear_y", "bogie_front_y")
START_MS = 1_780_000_000_000  # 2026-05-28T20:26:40Z, epoch ms


def _chunks(duration_s: float, chunk_s: float = 300.0, seed: int = 0):
    """Synthetic 4-channel data in chunks: broadband noise + a 0.9 Hz sway (continuous phase)."""
    rng = np.random.default_rng(seed)
    n_total = int(duration_s * FS)
    n_chunk = int(chunk_s * FS)
    for start in range(0, n_total, n_chunk):
        n = min(n_chunk, n_total - start)
        t = (start + np.arange(n)) / FS
        cols = {}
        for i, ch in enumerate(CHANNELS):
            x = 0.15 * rng.standard_normal(n)
            if ch.endswith("_y") and ch.startswith("carbody"):
                x += 0.4 * np.sin(2 * np.pi * 0.9 * t + i)
            cols[ch] = x.astype(np.float32)
        yield t, cols


def _gps(duration_s: float, path: Path) -> None:
    """1 Hz GPS CSV (time_utc_ms, latitude, longitude, speed_mps) on a north-south line at 55 m/s."""
    t = np.arange(0, duration_s, 1.0)
    lat = 30.0 + 55.0 * t / 111195.0
    import pandas as pd

    pd.DataFrame({"time_utc_ms": START_MS + (t * 1000).astype(np.int64), "latitude": lat,
                  "longitude": np.full_like(t, 114.0), "speed_mps": np.full_like(t, 55.0)}).to_csv(path, index=False)


def write_parquet(duration_s: float, path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    writer = None
    for t, cols in _chunks(duration_s):
        table = pa.table({"time_s": pa.array(t), **{k: pa.array(v) for k, v in cols.items()}})
        if writer is None:
            meta = {b"carsway": json.dumps({"accel_unit": "m/s^2", "vehicle": "bench",
                                            "start_time_utc": "2026-05-28T20:26:40Z"}).encode()}
            writer = pq.ParquetWriter(path, table.schema.with_metadata(meta))
        writer.write_table(table, row_group_size=60_000)
    writer.close()


def write_csv(duration_s: float, path: Path) -> None:
    import pyarrow as pa
    import pyarrow.csv as pcsv

    with open(path, "wb") as fh:
        first = True
        for t, cols in _chunks(duration_s):
            ms = START_MS + np.round(t * 1000).astype(np.int64)
            table = pa.table({"time_utc_ms": ms, **{f"{k} [m/s^2]": np.round(v, 4) for k, v in cols.items()}})
            pcsv.write_csv(table, fh, pcsv.WriteOptions(include_header=first))
            first = False


FLOOR = r"""
import sys, numpy as np, time
path, kind = sys.argv[1], sys.argv[2]
t0 = time.perf_counter()
if kind == "parquet":
    import pyarrow.parquet as pq
    table = pq.read_table(path)
else:
    import pyarrow.csv as pcsv
    table = pcsv.read_csv(path)
n = int(5 * 1000)
for name in table.column_names[1:]:
    x = table.column(name).to_numpy().astype(np.float64)
    k = len(x) // n
    np.fft.rfft(x[: k * n].reshape(k, n), axis=1)
print(time.perf_counter() - t0)
"""


def _measure(argv) -> tuple[float, float]:
    wrapper = [sys.executable, "-c",
               "import resource,subprocess,sys,time;t=time.perf_counter();"
               "r=subprocess.run(sys.argv[1:]);w=time.perf_counter()-t;"
               "print(w, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss/1024.0, file=sys.stderr);"
               "sys.exit(r.returncode)"] + list(argv)
    p = subprocess.run(wrapper, capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"{argv} failed:\n{p.stderr[-2000:]}")
    wall, peak = p.stderr.strip().splitlines()[-1].split()
    return float(wall), float(peak)


INPROC = r"""
import sys, time, numpy as np, pyarrow.parquet as pq
from carsway.ingest import open_log, read_log
from carsway.analysis import analyze
path, gps, repeat = sys.argv[1], sys.argv[2], int(sys.argv[3])
def floor():
    table = pq.read_table(path)
    n = 5000
    for name in table.column_names[1:]:
        x = table.column(name).to_numpy().astype(np.float64)
        k = len(x) // n
        np.fft.rfft(x[: k * n].reshape(k, n), axis=1)
def ours():
    analyze(open_log(path), gps_log=read_log(gps))
res = {}
for name, fn in (("floor", floor), ("analyze", ours)):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter(); fn(); times.append(time.perf_counter() - t0)
    res[name] = min(times)
print(res["floor"], res["analyze"])
"""


def best(argv, repeat):
    runs = [_measure(argv) for _ in range(repeat)]
    return min(r[0] for r in runs), max(r[1] for r in runs)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--hours-long", type=float, default=8.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--keep", type=Path)
    args = ap.parse_args()
    carsway = str(Path(sys.executable).with_name("carsway"))
    tmp = Path(args.keep or tempfile.mkdtemp(prefix="carsway-bench-"))
    tmp.mkdir(parents=True, exist_ok=True)
    print(f"load average before: {os.getloadavg()[0]:.2f}; cores: {os.cpu_count()}")
    pq_path, csv_path, gps_path = tmp / "one_hour.parquet", tmp / "one_hour.csv", tmp / "gps.csv"
    if not pq_path.exists():
        write_parquet(3600.0, pq_path)
        write_csv(3600.0, csv_path)
        _gps(3600.0, gps_path)
    print(f"1 h x 4 ch x 1 kHz: Parquet {pq_path.stat().st_size / 1e6:.0f} MB, CSV {csv_path.stat().st_size / 1e6:.0f} MB")
    rows = []
    for kind, path in (("parquet", pq_path), ("csv", csv_path)):
        floor = best([sys.executable, "-c", FLOOR, str(path), kind], args.repeat)
        for label, extra in (("analyze --no-figures", ["--no-figures"]), ("analyze (with figures)", [])):
            out = tmp / f"out-{kind}-{len(extra)}"
            shutil.rmtree(out, ignore_errors=True)
            res = best([carsway, "analyze", str(path), "--gps", str(gps_path), "--out", str(out), "--force", *extra],
                       args.repeat)
            rows.append((kind, label, res, floor))
    print("end to end (fresh process each: interpreter start, imports, read, analysis, writing):")
    print(f"{'log':8} {'what':24} {'wall s':>8} {'peak MB':>8} {'floor s':>8} {'floor MB':>8} {'x floor':>8}")
    for kind, label, (w, m), (fw, fm) in rows:
        print(f"{kind:8} {label:24} {w:8.2f} {m:8.0f} {fw:8.2f} {fm:8.0f} {w / fw:8.2f}")
    p = subprocess.run([sys.executable, "-c", INPROC, str(pq_path), str(gps_path), str(args.repeat)],
                       capture_output=True, text=True, check=True)
    f_in, a_in = (float(v) for v in p.stdout.split())
    print(f"in one process, after imports (Parquet): floor {f_in:.2f} s, read + analysis {a_in:.2f} s, "
          f"x floor {a_in / f_in:.2f}")
    if args.hours_long > 0:
        long_path = tmp / "long.parquet"
        if not long_path.exists():
            write_parquet(args.hours_long * 3600.0, long_path)
        out = tmp / "out-long"
        shutil.rmtree(out, ignore_errors=True)
        w, m = _measure([carsway, "analyze", str(long_path), "--out", str(out), "--force", "--no-figures"])
        print(f"{args.hours_long:g} h Parquet ({long_path.stat().st_size / 1e9:.2f} GB): analyze --no-figures "
              f"{w:.1f} s, peak memory {m:.0f} MB (target < 1500 MB)")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    if not args.keep:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
