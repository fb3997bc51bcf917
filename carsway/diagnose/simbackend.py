"""The time-simulation back-end: the nonlinear model along representative segments of each speed bin.

"Simulate the vehicle along the recording's own speed profile (and sensor
positions)" (issue 5 §1).  Simulating every second of a long recording would
repeat the same physics many times; carsway simulates, for every speed bin
the recording covers, one segment of ``sim_segment_s`` at the bin's mean
recorded speed (the first ``sim_settle_s`` are discarded), on a track
synthesised from the assumed spectrum with the fitted level and slope.  All
speed bins and all parameter variants of a structure run as one batch of
:func:`carsway.model.simulation.simulate` (integrated together; variants share
the track realisation - common random numbers - so that their differences are
not masked by the track's randomness).

The simulated accelerometers sit where the recording's are
(:mod:`carsway.diagnose.sensors`); for every lateral sensor two more are
recorded 1 m ahead and 1 m above, so that sensor-position mechanisms are
linear combinations of recorded signals (notes §1.1), and gravity projection
``g phi`` is added from the body roll (notes §11 8a).  The simulated signals
go through the same decimation, windowing and grouping as the recording
(:mod:`carsway.diagnose.features`).
"""

from __future__ import annotations

import os
from dataclasses import replace

import numpy as np
import pandas as pd

from carsway.diagnose.config import DiagnoseConfig
from carsway.diagnose.features import FeatureSet, decimate_channel, features_from_windows, window_spectra
from carsway.diagnose.predict import Structure, mechanism_theta, retuned_params, track_input
from carsway.diagnose.sensors import SensorLayout
from carsway.model.params import STANDARD_GRAVITY_MPS2, VehicleParams

#: Output rate of the simulation [Hz] before the same decimation as the recording.
SIM_FS_HZ = 100.0
#: Worker processes for the batches (the machine's cores, at most 2).
N_JOBS = max(1, min(2, os.cpu_count() or 1))
#: The cost of a batched simulation per simulated second, in members: a fixed part per integration step
#: that equals this many members' own arithmetic.  Measured at stop 20 on the 2-core benchmark machine
#: (the original vehicle, 7 to 56 members, 50 s, in turn): 36 ms per simulated second plus 1.5 ms per
#: member and second, so up to a few tens of members numpy's per-call overhead, not the members, sets
#: the cost - and a batch split over processes by members gained nothing (7 members: 2.3-2.7 s in one
#: process, 3.3-3.4 s in two; 56: 6.0-7.0 s against 6.0-6.3 s, the signals pickled back).
STEP_COST_MEMBERS = 24.0


def _simulate_part(a, lo, hi):
    from carsway.model.simulation import simulate

    r = simulate(a["plist"][lo:hi], a["vlist"][lo:hi], a["seg"], track=a["track"], seed=a["seed"],
                 fs_out_hz=SIM_FS_HZ, sensors=a["sensors"], dofs="17", gravity_projection=False)
    return ({k: np.atleast_2d(v) for k, v in r.accelerations.items()},
            {k: np.atleast_2d(v) for k, v in r.states.items()})


def simulate_batch(plist, vlist, seg, track, sensors, seed) -> "_Batch":
    """One batched simulation in this process.

    A member that leaves the track (or whose integration fails) stops the whole batched call, so the batch
    is then simulated member by member and a failing member's signals are NaN: the features mark its
    speed bins unstable (a vehicle that derails is not a fit), and the other variants are kept.
    """
    from carsway.diagnose._blas import blas_threads
    from carsway.errors import ConvergenceError

    a = {"plist": plist, "vlist": vlist, "seg": seg, "track": track, "seed": seed, "sensors": sensors}
    n = len(plist)
    with blas_threads(1):
        try:
            return _Batch(_simulate_part(a, 0, n))
        except ConvergenceError:
            if n == 1:
                raise
        members = []
        for i in range(n):
            try:
                members.append(_simulate_part(a, i, i + 1))
            except ConvergenceError:
                members.append(None)
    good = next((m for m in members if m is not None), None)
    if good is None:
        raise ConvergenceError(f"every member of a simulated batch failed (speeds {vlist} m/s)")
    nan = tuple({k: np.full_like(v, np.nan) for k, v in d.items()} for d in good)
    members = [m if m is not None else nan for m in members]
    return _Batch(tuple({k: np.concatenate([m[j][k] for m in members]) for k in good[j]} for j in range(2)))


class _Batch:
    """Accelerations and states of a simulated batch, member by member."""

    def __init__(self, signals):
        self.acc, self.states = signals
        self.batch = True

    def member(self, i):
        from types import SimpleNamespace

        return SimpleNamespace(accelerations={k: v[i] for k, v in self.acc.items()},
                               states={k: v[i] for k, v in self.states.items()})


#: Wall time spent in batched simulations since import [s] (for the timings of a diagnosis).
WALL = {"simulate_s": 0.0, "member_s": 0.0}


def plan_jobs(batches, n_jobs: int) -> list[tuple[int, int, int]]:
    """Jobs ``(batch, first vehicle, end vehicle)`` for ``batches`` of ``(vehicles, speeds)`` on ``n_jobs``
    processes, the costliest first.

    A job costs ``STEP_COST_MEMBERS + members`` per simulated second.  Starting from one job per batch,
    the costliest job of more than one vehicle is cut in two by vehicles as long as that shortens the
    longest-processing-time-first schedule (Graham, SIAM J. Appl. Math. 17 (1969) 416-429): two or more
    batches of a few members run side by side, a batch of many vehicles is shared out.
    """
    def cost(j):
        return STEP_COST_MEMBERS + (j[2] - j[1]) * batches[j[0]][1]

    def makespan(jobs):
        load = [0.0] * max(1, n_jobs)
        for j in sorted(jobs, key=cost, reverse=True):
            load[load.index(min(load))] += cost(j)
        return max(load)

    jobs = [(g, 0, v) for g, (v, _) in enumerate(batches) if v > 0]
    while n_jobs > 1:
        cut = [j for j in jobs if j[2] - j[1] > 1]
        if not cut:
            break
        big = max(cut, key=cost)
        mid = (big[1] + big[2] + 1) // 2
        trial = [j for j in jobs if j != big] + [(big[0], big[1], mid), (big[0], mid, big[2])]
        if makespan(trial) >= makespan(jobs):
            break
        jobs = trial
    return sorted(jobs, key=cost, reverse=True)


def simulation_available() -> bool:
    try:
        import carsway.model.simulation  # noqa: F401
    except ImportError:
        return False
    return True


class NotSimulable(Exception):
    """The structure cannot be expressed in the time simulation (e.g. an aerodynamic force input)."""


class SimulationPredictor:
    """Features of structures from batched time simulations at the recording's bin speeds."""

    backend = "simulation"

    def __init__(self, params: VehicleParams, layout: SensorLayout, rec: FeatureSet, config: DiagnoseConfig,
                 bins=None):
        self.params = params
        self.layout = layout
        self.rec = rec
        self.config = config
        self.bins = np.flatnonzero(rec.ok_bins()) if bins is None else np.asarray(bins, int)
        self.n_evals = 0
        self.member_seconds = 0.0
        self._cache = {}

    # --- building one batch -------------------------------------------------------------
    def vehicle(self, structure: Structure, theta: dict) -> VehicleParams:
        p = retuned_params(self.params, theta)
        for m in structure.mechanisms:
            if not m.simulated:
                raise NotSimulable(f"{m.key} has no expression in the time simulation")
            q = m.vehicle(p, mechanism_theta(theta, m))
            if q is not None:
                p = q
        return p

    def track(self, structure: Structure, theta: dict, length_m: float):
        from carsway.diagnose.twin import truth_track

        ti = track_input(self.config, theta)
        for m in structure.mechanisms:
            ti = m.track(ti, mechanism_theta(theta, m))
        return truth_track(length_m, ti.spectrum, ti.level, ti.slope, seed=self.config.seed,
                           long_wave_gain=ti.long_wave_gain, corner_m=ti.long_wave_corner_m)

    def _sensors(self):
        from carsway.model.simulation import Sensor

        out = []
        for s in self.layout.sensors:
            x, y, z = s.point_m
            out += [Sensor(s.channel, s.body, (x, y, z), "y"), Sensor(f"{s.channel}@dx", s.body, (x + 1.0, y, z), "y"),
                    Sensor(f"{s.channel}@dz", s.body, (x, y, z + 1.0), "y")]
        return out

    def features_batch(self, structure: Structure, thetas) -> list:
        """(FeatureSet, stable) for every ``theta`` of ``thetas``."""
        return self.features_many([(structure, th) for th in thetas])

    def features_many(self, items, segment_s: float | None = None) -> list:
        """(FeatureSet, stable) for every ``(structure, theta)`` of ``items``, one simulate call per track.

        The batches (one per track, or a share of its vehicles: :func:`plan_jobs`) run over ``N_JOBS``
        forked processes, each simulating and reducing its own to features, so only features come back.
        Which process runs a batch does not change a number; which members share a batch does (simulate
        takes one time step for a batch, from its slowest speeds, and the last bits follow the array
        length), so every job holds all speed bins of its vehicles.
        """
        import time

        from carsway.diagnose._pool import fork_map

        cfg = self.config
        seg = cfg.sim_segment_s if segment_s is None else float(segment_s)
        speeds = self.rec.speeds_mps[self.bins]
        groups = {}
        for i, (st, th) in enumerate(items):
            ti = track_input(cfg, th)
            for m in st.mechanisms:
                ti = m.track(ti, mechanism_theta(th, m))
            groups.setdefault((ti.level, ti.slope, ti.long_wave_gain, ti.long_wave_corner_m), []).append(i)
        length = float(speeds.max()) * seg + 600.0
        sens = self._sensors()
        batches = []
        for idx in groups.values():
            # one simulation per distinct vehicle: sensor-side mechanisms (post-processing) share it
            vehicles, where, slot = [], {}, {}
            for i in idx:
                v = self.vehicle(*items[i])
                if v not in where:
                    where[v] = len(vehicles)
                    vehicles.append(v)
                slot[i] = where[v]
            st0, th0 = items[idx[0]]
            batches.append((idx, vehicles, slot, self.track(st0, th0, length)))
        jobs = plan_jobs([(len(b[1]), len(speeds)) for b in batches], N_JOBS)

        def run(j):
            g, lo, hi = jobs[j]
            idx, vehicles, slot, trk = batches[g]
            plist = [v for v in vehicles[lo:hi] for _ in speeds]
            vlist = [float(s) for _ in vehicles[lo:hi] for s in speeds]
            try:
                res = simulate_batch(plist, vlist, seg, trk, sens, cfg.seed)
            except Exception as exc:  # noqa: BLE001 - raised again in the parent (see fork_map)
                return exc
            return [(i, self._features(res, list(range((slot[i] - lo) * len(speeds),
                                                             (slot[i] - lo + 1) * len(speeds))), *items[i]))
                    for i in idx if lo <= slot[i] < hi]

        t0 = time.perf_counter()
        done = fork_map(run, len(jobs), N_JOBS if len(jobs) > 1 else 1)
        n_members = sum(len(b[1]) for b in batches) * len(speeds)
        WALL["simulate_s"] += time.perf_counter() - t0
        WALL["member_s"] += n_members * seg
        out = [None] * len(items)
        for r in done:
            if isinstance(r, Exception):
                raise r
            for i, f in r:
                out[i] = f
        self.member_seconds += n_members * seg
        self.n_evals += len(items)
        return out

    def features(self, structure: Structure, theta: dict):
        return self.features_batch(structure, [theta])[0]

    # --- simulated signals -> features ---------------------------------------------------------
    def _signals(self, res, member: int, structure: Structure, theta: dict) -> dict:
        r = res.member(member)
        settle = int(round(self.config.sim_settle_s * SIM_FS_HZ))
        chans, states = {}, {}
        grav = 1.0 if self.config.sensor_gravity else 0.0
        for s in self.layout.sensors:
            roll_key = "carbody_roll_rad" if s.body == "carbody" else f"{s.body}_roll_rad"
            roll = np.asarray(r.states.get(roll_key, 0.0), float)[settle:]
            g = grav * STANDARD_GRAVITY_MPS2 * roll
            for suffix in ("", "@dx", "@dz"):
                chans[f"{s.channel}{suffix}"] = np.asarray(r.accelerations[f"{s.channel}{suffix}"], float)[settle:] + g
            states[f"{s.channel}@roll"] = roll
            states[f"{s.channel}@gravity"] = grav
        for m in structure.mechanisms:
            chans = m.post(chans, SIM_FS_HZ, states, mechanism_theta(theta, m), self.layout.sensors)
        return {s.channel: chans[s.channel] for s in self.layout.sensors}

    def _features(self, res, members, structure: Structure, theta: dict):
        cfg = self.config
        channels = list(self.layout.channels)
        p_all, pxy_all, rows, series = [], [], [], []
        unstable = np.zeros(len(self.rec.bins), bool)
        freq = None
        for k, (mi, bi) in enumerate(zip(members, self.bins)):
            sig = self._signals(res, mi, structure, theta)
            dec = {}
            for ch in channels:
                y, _ = decimate_channel(sig[ch], SIM_FS_HZ, cfg.fs_hz)
                dec[ch] = y
            if not all(np.all(np.isfinite(v)) for v in dec.values()):
                unstable[bi] = True
            f, starts, p, pxy, valid = window_spectra(dec, cfg.fs_hz, cfg.segment_s, self.rec.pairs)
            freq = f
            b = self.rec.bins[bi]
            for i in range(len(starts)):
                rows.append({"recording": k, "t_start_s": starts[i] / cfg.fs_hz, "speed_mps": b.speed_mps,
                             "speed_min_mps": b.speed_mps, "speed_max_mps": b.speed_mps, "valid": bool(valid[i]),
                             "bin": bi, "usable": bool(valid[i]), "reason": "", "bin_lo_mps": b.lo_mps,
                             "bin_hi_mps": b.hi_mps})
            p_all.append(p)
            pxy_all.append(pxy)
            series.append({"fs_hz": cfg.fs_hz, "t0_s": 0.0, "channels": dec})
        table = pd.DataFrame(rows)
        win = {"freq": freq, "p": np.concatenate(p_all), "pxy": np.concatenate(pxy_all), "table": table,
               "series": series}
        sim_cfg = replace(cfg, min_segments=2)
        fs = features_from_windows(win, channels, sim_cfg, self.rec.pairs, source="simulation", forced_bins=table)
        fs = _align_bins(fs, self.rec)
        return fs, ~unstable


def _align_bins(fs: FeatureSet, rec: FeatureSet) -> FeatureSet:
    """Put the simulated bins on the recording's bin index (NaN where a bin was not simulated)."""
    nb = len(rec.bins)
    pos = {}
    for i, b in enumerate(fs.bins):
        for j, rb in enumerate(rec.bins):
            if abs(b.lo_mps - rb.lo_mps) < 1e-6:
                pos[i] = j

    def put(a, fill=np.nan):
        out = np.full((nb,) + a.shape[1:], fill, dtype=a.dtype if a.dtype.kind == "c" else float)
        for i, j in pos.items():
            out[j] = a[i]
        return out

    return replace(fs, bins=rec.bins, psd=put(fs.psd), n_avg=put(fs.n_avg, 0.0), band_level=put(fs.band_level),
                   band_nu=put(fs.band_nu, 0.0), class_level=put(fs.class_level), class_nu=put(fs.class_nu, 0.0),
                   class_amp=put(fs.class_amp), csd=put(fs.csd), coherence=put(fs.coherence),
                   sperling=put(fs.sperling), sperling_n=put(fs.sperling_n, 0.0), dominant_hz=put(fs.dominant_hz),
                   sway_rms=put(fs.sway_rms))
