"""Fleet benchmark: throughput on 1 and 2 workers, per-log overhead, peak memory per worker.

Data: the demo fleet generator (``carsway.fleet.demo``), default 1,000 logs of
10 minutes, 4 channels (carbody y/z, two bogie frames y) at 200 Hz as Parquet
(float32 channels, float64 time and GPS columns at 1 Hz), about 3.5 MB each.
The logs are written once into ``benchmarks/out/fleet-logs-<n>x<duration>s``
and reused.

Measured, in this order (each fleet run into a fresh dataset, summaries off):

* floor: ``analyze(open_log(path))`` in this process on every ``--ref-every``-th
  log - what analysing one log costs without the fleet;
* paired overhead, on the same sampled logs, alternating in random order (robust to load and to the
  drift of this machine's speed, which moves a floor measured a minute apart by up to 20 %): in a
  pool worker (the floor and the work unit, the driver writing on the other core: the default path)
  and in this process (the work unit plus the partition file and journal line: the ``--jobs 1`` path);
* with ``--abba BLOCKS``: scaling from 1 to 2 pool workers on blocks of the logs in A-B-B-A order
  (drift cancels);
* ``--jobs 1`` (in-process), a process pool of 1 worker and of 2 workers,
  optionally a Dask LocalCluster of 1 and 2 worker processes (``--dask``);
* the re-run with nothing to do (hashing and skipping every log);
* the fleet summaries over the whole dataset.

Figures printed: wall time, logs/s, per-log time against the floor
(overhead), CPU time per log of the driver and its workers against the
floor's (the overhead figure that other load on the machine does not
distort), scaling from 1 to 2 workers, throughput per block of 100 logs
(steadiness), peak resident memory of each worker (VmHWM; a forked pool worker
counts the pages it shares with the driver), and the load average before and
after each step (the machine is shared: a load above the core count makes
the 2-worker figure pessimistic).

Run: ``.venv/bin/python benchmarks/bench_fleet.py [--logs 1000] [--duration 600] [--dask]``.
No assertions.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def load() -> str:
    return "/".join(f"{x:.2f}" for x in os.getloadavg())


def make_logs(n: int, duration_s: float, fs_hz: float, jobs: int) -> Path:
    from carsway.fleet.demo import write_demo_fleet

    root = HERE / "out" / f"fleet-logs-{n}x{duration_s:g}s-{fs_hz:g}hz"
    done = root / "DONE"
    if done.exists():
        return root / "logs"
    shutil.rmtree(root, ignore_errors=True)
    t = time.perf_counter()
    write_demo_fleet(root, n_logs=n, n_vehicles=8, duration_s=duration_s, fs_hz=fs_hz, jobs=jobs)
    done.write_text("complete\n")
    print(f"generated {n} logs in {time.perf_counter() - t:.0f} s -> {root}")
    return root / "logs"


def self_cpu_s() -> float:
    """CPU time [s] of this process only (the driver of a pool run)."""
    return time.process_time()


def cpu_s() -> float:
    """CPU time [s] of this process and its finished children (pool workers once joined)."""
    import resource

    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def floor(logs: list[Path], every: int) -> tuple[float, float]:
    """Mean in-process wall and CPU time [s] of analyze(open_log(path)) over every ``every``-th log."""
    import warnings

    from carsway.analysis import analyze
    from carsway.ingest import open_log

    sample = logs[::every]
    times, cpus = [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        analyze(open_log(sample[0]))  # warm-up (imports, caches)
        for p in sample:
            t, c = time.perf_counter(), time.process_time()
            analyze(open_log(p))
            times.append(time.perf_counter() - t)
            cpus.append(time.process_time() - c)
    return statistics.fmean(times), statistics.fmean(cpus)


def paired_overhead(logs: list[Path], every: int) -> list[float]:
    """Per-log overhead of the fleet's work, measured in pairs on the same log.

    For each sampled log, in random order: the floor ``analyze(open_log(p))``
    and everything the fleet does for that log in one process - content hash,
    stamp, :func:`analyze_task` (analysis, fleet columns, Arrow table,
    summary), writing its partition file and its journal line.  Pairs share
    the machine's momentary load, so the median ratio is a fair estimate even
    when other work runs.
    """
    import random
    import tempfile
    import warnings

    from carsway.analysis import analyze
    from carsway.fleet import FleetDataset, FleetSettings, LogTask, analyze_task, log_key
    from carsway.ingest import open_log

    rng = random.Random(0)
    settings = FleetSettings()
    ratios = []
    with tempfile.TemporaryDirectory(dir=HERE / "out") as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = FleetDataset(Path(tmp) / "ds", create=True)

        def fleet_one(p):
            task = LogTask(path=str(p), key=log_key(p), settings=settings)
            out = analyze_task(task)
            rel = ds.partition_path(out.key, out.vehicle, out.date)
            ds.write_partition(rel, out.windows)
            ds.record({"key": out.key, "path": out.path, "status": out.status, "summary": out.summary,
                       "partition": rel})

        def floor_one(p):
            analyze(open_log(p))

        floor_one(logs[0])
        fleet_one(logs[0])
        for p in logs[::every]:
            times = {}
            for name in rng.sample(["floor", "fleet"], 2):
                t = time.perf_counter()
                (floor_one if name == "floor" else fleet_one)(p)
                times[name] = time.perf_counter() - t
            ratios.append(times["fleet"] / times["floor"] - 1)
        ds.close()
    return ratios


def _worker_floor(path: str) -> float:
    """In a pool worker: ``analyze(open_log(path))``, its wall time [s]."""
    import warnings

    from carsway.analysis import analyze
    from carsway.ingest import open_log

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t = time.perf_counter()
        analyze(open_log(path))
        return time.perf_counter() - t


def _worker_task(task):
    """In a pool worker: the fleet's work unit, and its wall time [s] as the worker saw it."""
    from carsway.fleet import analyze_task

    t = time.perf_counter()
    out = analyze_task(task)
    return time.perf_counter() - t, out


def paired_overhead_pool(logs: list[Path], every: int) -> list[float]:
    """Per-log overhead of the fleet's work unit in a pool worker, paired on the same log.

    The fleet's default path (``--jobs`` = cores): one pool worker runs, for
    each sampled log in random order, the floor ``analyze(open_log(p))`` and
    :func:`analyze_task` (hash on its second thread, fleet columns, Arrow
    table, summary, pickling back), each timed inside the worker; meanwhile the
    driver does its real share for each outcome (partition file, journal line)
    on the other core, as in a fleet run.
    """
    import random
    import tempfile
    from concurrent.futures import ProcessPoolExecutor

    from carsway.fleet import FleetDataset, FleetSettings, LogTask, log_key
    from carsway.fleet.backends import _init_worker

    rng = random.Random(1)
    settings = FleetSettings()
    ratios = []
    with tempfile.TemporaryDirectory(dir=HERE / "out") as tmp, \
            ProcessPoolExecutor(1, initializer=_init_worker, initargs=(max(1, (os.cpu_count() or 1)),)) as pool:
        ds = FleetDataset(Path(tmp) / "ds", create=True)
        pending_write = None

        def drive(out):
            rel = ds.partition_path(out.key, out.vehicle, out.date)
            ds.write_partition(rel, out.windows)
            ds.record({"key": out.key, "path": out.path, "status": out.status, "summary": out.summary,
                       "partition": rel})

        pool.submit(_worker_floor, str(logs[0])).result()
        pool.submit(_worker_task, LogTask(path=str(logs[0]), key=log_key(logs[0]), settings=settings)).result()
        for p in logs[::every]:
            times = {}
            for name in rng.sample(["floor", "fleet"], 2):
                if name == "floor":
                    fut = pool.submit(_worker_floor, str(p))
                else:
                    fut = pool.submit(_worker_task, LogTask(path=str(p), key=log_key(p), settings=settings))
                if pending_write is not None:  # the driver's share of the previous log, while the worker runs
                    drive(pending_write)
                    pending_write = None
                r = fut.result()
                if name == "floor":
                    times["floor"] = r
                else:
                    times["fleet"], pending_write = r
            ratios.append(times["fleet"] / times["floor"] - 1)
        ds.close()
    return ratios


def fleet_run(logs_dir, name: str, **kw) -> dict:
    from carsway.fleet import FleetDataset, run_fleet

    out = HERE / "out" / f"fleet-ds-{name}"
    shutil.rmtree(out, ignore_errors=True)
    before = load()
    t, c, d = time.perf_counter(), cpu_s(), self_cpu_s()
    run = run_fleet(logs_dir if isinstance(logs_dir, list) else [logs_dir], out, summarise=False, **kw)
    wall, cpu, driver = time.perf_counter() - t, cpu_s() - c, self_cpu_s() - d
    entries = [e for e in FleetDataset(out).entries.values() if e["status"] == "done"]
    stamps = sorted(e["analysed_utc"] for e in entries)
    import pandas as pd

    ts = pd.to_datetime(pd.Series(stamps))
    blocks = []
    for i in range(100, len(ts) + 1, 100):
        dt = (ts.iloc[i - 1] - ts.iloc[i - 100]).total_seconds()
        blocks.append(99 / dt if dt > 0 else float("nan"))
    workers = {}
    for e in entries:
        workers[e["worker"]] = max(workers.get(e["worker"], 0.0), e["peak_rss_mb"])
    return {"name": name, "wall_s": wall, "cpu_s": cpu, "driver_cpu_s": driver, "n": run.counts.done, "failed": run.counts.failed,
            "blocks": blocks, "workers": workers, "load_before": before, "load_after": load(), "out": out}


def scaling_abba(logs: list[Path], n_blocks: int) -> tuple[list[float], list[float]]:
    """Wall times of 1- and 2-worker pool runs on the same blocks of logs, in A-B-B-A order.

    The machine's speed drifts by up to 20 % within minutes; alternating the order block by
    block (1 then 2 workers, then 2 then 1, ...) makes a linear drift cancel in the sums.
    Each run is a fresh fleet run into a fresh dataset (its start-up included).
    """
    from carsway.fleet import run_fleet

    size = len(logs) // n_blocks
    t1, t2 = [], []
    for b in range(n_blocks):
        block = logs[b * size:(b + 1) * size]
        order = (1, 2) if b % 2 == 0 else (2, 1)
        for jobs in order:
            out = HERE / "out" / f"fleet-ds-abba-{jobs}"
            shutil.rmtree(out, ignore_errors=True)
            t = time.perf_counter()
            run_fleet(block, out, jobs=jobs, in_process=False, summarise=False)
            (t1 if jobs == 1 else t2).append(time.perf_counter() - t)
        print(f"  block {b + 1}/{n_blocks} ({len(block)} logs): 1 worker {t1[-1]:.1f} s, 2 workers {t2[-1]:.1f} s "
              f"-> {t1[-1] / t2[-1]:.2f}x (load {load()})", flush=True)
    return t1, t2


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=600.0, help="log length [s]")
    ap.add_argument("--fs", type=float, default=200.0, help="sample rate [Hz]")
    ap.add_argument("--ref-every", type=int, default=20, help="floor measured on every N-th log")
    ap.add_argument("--pairs-every", type=int, default=5, help="paired overhead on every N-th log")
    ap.add_argument("--dask", action="store_true", help="also measure a Dask LocalCluster of 1 and 2 workers")
    ap.add_argument("--skip-inprocess", action="store_true")
    ap.add_argument("--skip-runs", action="store_true", help="no whole-fleet runs: floor, A-B-B-A and pairs only")
    ap.add_argument("--subset", type=int, help="use only the first N logs of the generated set")
    ap.add_argument("--repeat", type=int, default=1, help="repeat the pool runs (1 and 2 workers, alternating)")
    ap.add_argument("--abba", type=int, default=0, metavar="BLOCKS",
                    help="also measure scaling on BLOCKS blocks of the logs, 1 and 2 workers in A-B-B-A order")
    args = ap.parse_args()

    print(f"machine: {os.cpu_count()} CPUs, load average {load()} (1/5/15 min)")
    # the floor and the in-process run with the threads a pool worker has (one OpenBLAS thread: its
    # spinning threads only burn CPU; see carsway/fleet/threads.py), so that CPU times compare
    from carsway.fleet.threads import limit_threads

    limit_threads(1, arrow=os.cpu_count())
    logs_dir = make_logs(args.logs, args.duration, args.fs, jobs=2)
    logs = sorted(logs_dir.rglob("*.parquet"))
    if args.subset:
        logs = logs[: args.subset]
        logs_dir = logs  # run_fleet takes the list of files
    size_mb = sum(p.stat().st_size for p in logs) / 1e6
    print(f"data: {len(logs)} logs x {args.duration:g} s, 4 channels at {args.fs:g} Hz, Parquet, "
          f"{size_mb / len(logs):.2f} MB each ({size_mb / 1e3:.2f} GB)")

    ref, ref_cpu = floor(logs, args.ref_every)
    print(f"floor: analyze(open_log(log)) in-process: {ref * 1e3:.0f} ms per log, {ref_cpu * 1e3:.0f} ms CPU "
          f"(mean of {len(logs[::args.ref_every])} logs; load {load()})")

    if args.abba:
        t1, t2 = scaling_abba(logs, args.abba)
        per = [a / b for a, b in zip(t1, t2)]
        print(f"scaling 1 -> 2 pool workers, A-B-B-A over {args.abba} blocks: {sum(t1) / sum(t2):.2f}x "
              f"(blocks {min(per):.2f}x .. {max(per):.2f}x)")
    ratios = paired_overhead_pool(logs, args.pairs_every)
    q = statistics.quantiles(ratios, n=4)
    print(f"paired per-log overhead in a pool worker (the default path: work unit vs floor on the same log, "
          f"driver writing on the other core; {len(ratios)} pairs): median {100 * statistics.median(ratios):+.1f} % "
          f"(quartiles {100 * q[0]:+.1f} % .. {100 * q[2]:+.1f} %)")
    ratios = paired_overhead(logs, args.pairs_every)
    q = statistics.quantiles(ratios, n=4)
    print(f"paired per-log overhead in one process (the --jobs 1 path: work unit, partition file and journal "
          f"line one after the other vs floor; {len(ratios)} pairs): median {100 * statistics.median(ratios):+.1f} % "
          f"(quartiles {100 * q[0]:+.1f} % .. {100 * q[2]:+.1f} %)")

    if args.skip_runs:
        return
    runs = []
    if not args.skip_inprocess:
        runs.append(fleet_run(logs_dir, "inprocess", jobs=1))
    # a pool of one worker (not in-process): the code path of --jobs 2 with one process doing the work
    for i in range(args.repeat):
        tag = "" if args.repeat == 1 else f"#{i + 1}"
        runs.append(fleet_run(logs_dir, f"pool1{tag}", jobs=1, in_process=False))
        runs.append(fleet_run(logs_dir, f"pool2{tag}", jobs=2))
    if args.dask:
        runs.append(fleet_run(logs_dir, "dask1", scheduler="local", jobs=1))
        runs.append(fleet_run(logs_dir, "dask2", scheduler="local", jobs=2))
    ref2, ref2_cpu = floor(logs, args.ref_every)
    print(f"floor again after the runs: {ref2 * 1e3:.0f} ms per log, {ref2_cpu * 1e3:.0f} ms CPU (load {load()})")
    base = statistics.fmean([ref, ref2])
    base_cpu = statistics.fmean([ref_cpu, ref2_cpu])

    print()
    print(f"{'run':<11} {'logs':>5} {'wall [s]':>9} {'logs/s':>7} {'per log [ms]':>13} {'vs floor':>9} "
          f"{'CPU/log [ms]':>13} {'vs floor':>9} {'logs/s per 100 (min..max)':>26}  "
          f"peak RSS per worker [MB]   load before -> after")
    by = {}
    for r in runs:
        per = r["wall_s"] / r["n"]
        by[r["name"]] = r
        b = r["blocks"]
        steady = f"{min(b):.2f}..{max(b):.2f}" if b else "-"
        rss = ", ".join(f"{v:.0f}" for v in sorted(r["workers"].values()))
        cpu = r["cpu_s"] / r["n"]
        print(f"{r['name']:<11} {r['n']:>5} {r['wall_s']:>9.1f} {r['n'] / r['wall_s']:>7.2f} {per * 1e3:>13.1f} "
              f"{100 * (per - base) / base:>+8.1f}% {cpu * 1e3:>13.1f} {100 * (cpu - base_cpu) / base_cpu:>+8.1f}% "
              f"{steady:>26}  {rss:<24}  {r['load_before']} -> {r['load_after']}")
    for i in range(args.repeat):
        tag = "" if args.repeat == 1 else f"#{i + 1}"
        p1, p2 = by[f"pool1{tag}"], by[f"pool2{tag}"]
        s = p1["wall_s"] / p2["wall_s"]
        # the driver is the serial part: with its CPU per log d and a worker's w, two workers on two
        # cores can at best reach 2 w / (w + d) times the throughput of one (if nothing else runs)
        d = p2["driver_cpu_s"] / p2["n"]
        w = (p2["cpu_s"] - p2["driver_cpu_s"]) / p2["n"]
        print(f"scaling 1 -> 2 pool workers{(' ' + tag) if tag else ''}: {s:.2f}x (efficiency {100 * s / 2:.0f} %); "
              f"driver {d * 1e3:.1f} ms CPU per log, worker {w * 1e3:.1f} ms: bound on 2 cores {2 * w / (w + d):.2f}x")
    if "dask1" in by and "dask2" in by:
        s = by["dask1"]["wall_s"] / by["dask2"]["wall_s"]
        print(f"scaling 1 -> 2 Dask workers: {s:.2f}x (efficiency {100 * s / 2:.0f} %)")
    for name in ("inprocess", "pool1", "pool1#1"):
        if name in by:
            per = by[name]["wall_s"] / by[name]["n"]
            cpu = by[name]["cpu_s"] / by[name]["n"]
            print(f"per-log overhead ({name}) against the floor: wall {100 * (per - base) / base:+.1f} % "
                  f"({(per - base) * 1e3:+.1f} ms per log), CPU {100 * (cpu - base_cpu) / base_cpu:+.1f} % "
                  f"({(cpu - base_cpu) * 1e3:+.1f} ms per log, driver and workers)")

    # re-run with nothing to do: hashing and skipping only
    from carsway.fleet import FleetDataset, run_fleet, summarise

    last = runs[-1]["out"]
    t = time.perf_counter()
    again = run_fleet(logs_dir if isinstance(logs_dir, list) else [logs_dir], last, jobs=2, summarise=False)
    print(f"re-run with nothing to do: {again.counts.skipped} skipped in {time.perf_counter() - t:.1f} s")
    t = time.perf_counter()
    s = summarise(FleetDataset(last))
    print(f"fleet summaries over {s.info['n_windows']} records: {time.perf_counter() - t:.1f} s")
    import pandas as pd

    t = time.perf_counter()
    w = pd.read_parquet(last / "windows")
    files = list((last / "windows").rglob("*.parquet"))
    print(f"pandas.read_parquet of the dataset: {len(w)} rows x {w.shape[1]} columns from {len(files)} files "
          f"({sum(f.stat().st_size for f in files) / len(files) / 1e3:.0f} kB each) in {time.perf_counter() - t:.2f} s")



if __name__ == "__main__":
    main()
