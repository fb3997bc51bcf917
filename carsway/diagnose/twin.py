"""Twin experiments: recordings from a truth model with a hidden mechanism, diagnosed blind, scored.

A truth model is the baseline vehicle plus, depending on the case kind,

* ``null`` - nothing (small random parameter deviations inside half the
  stated uncertainty);
* ``parameter`` - one file parameter off by 1.3-1.9 stated uncertainties;
* ``mechanism`` - one catalogue mechanism with random parameter values;
* ``pair`` - two mechanisms at once;
* ``outside`` - a change the catalogue does not contain (a failed secondary
  lateral damper, a broken anti-roll bar, much stiffer air springs).

The recording is simulated with the nonlinear time-domain model
(:func:`carsway.model.simulation.simulate`) along a realistic speed profile
(acceleration, plateaus, braking), on a track whose level and slope differ
from the spectrum the diagnosis assumes, with sensor noise and GPS speed
jitter.  The diagnosis receives only the :class:`~carsway.recording.Recording`
(metadata scrubbed) and the baseline vehicle: :func:`run_case` passes nothing
else, and :func:`carsway.diagnose.diagnose` accepts nothing else.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from carsway.model.params import STANDARD_GRAVITY_MPS2, VehicleParams, param_range
from carsway.recording import GpsTrack, Recording

#: Channels of a twin recording (a typical 4-channel field test, study §2.1, §4).
TWIN_CHANNELS = ("carbody_front_y", "carbody_rear_y", "bogie_front_y", "bogie_rear_y")


@dataclass(frozen=True)
class TwinTruth:
    """What the scorer knows and the diagnosis never sees."""

    case: str
    kind: str
    mechanisms: tuple
    values: dict
    params: VehicleParams
    track: dict
    sensor: dict = field(default_factory=dict)
    noise_rms_mps2: float = 0.005
    seed: int = 0

    def to_dict(self) -> dict:
        return {"case": self.case, "kind": self.kind, "mechanisms": list(self.mechanisms), "values": self.values,
                "track": self.track, "sensor": self.sensor, "noise_rms_mps2": self.noise_rms_mps2, "seed": self.seed}


# --------------------------------------------------------------------------- speed profile and track


def plateau_profile(speeds_kmh, hold_s: float, accel_mps2: float = 0.5, dwell_start_kmh: float = 30.0):
    """A run that accelerates through plateaus of ``hold_s`` at each speed, then brakes (a test run)."""
    from carsway.model.speed_profile import SpeedProfile

    t, v = [0.0], [dwell_start_kmh / 3.6]
    for s in speeds_kmh:
        target = s / 3.6
        t.append(t[-1] + abs(target - v[-1]) / accel_mps2)
        v.append(target)
        t.append(t[-1] + hold_s)
        v.append(target)
    t.append(t[-1] + (v[-1] - dwell_start_kmh / 3.6) / accel_mps2)
    v.append(dwell_start_kmh / 3.6)
    return SpeedProfile(np.array(t), np.array(v), "twin plateau profile")


def truth_track(length_m: float, spectrum: str = "tbt3352", level: float = 1.0, slope: float = 0.0,
                seed: int = 0, long_wave_gain: float = 1.0, corner_m: float = 60.0):
    """A synthesised track whose PSD is ``level * S(k) * (k * 30 m)^slope`` (and a long-wave factor)."""
    from carsway.model.track import TrackIrregularity, synthesize_irregularity

    base = synthesize_irregularity(length_m, dx_m=0.25, spectrum=spectrum, seed=seed)
    k = np.fft.rfftfreq(len(base.distance_m), 0.25)
    with np.errstate(divide="ignore"):
        shape = level * np.where(k > 0, (k * 30.0) ** slope, 0.0)
        if long_wave_gain != 1.0:
            u = np.where(k > 0, 1.0 / (np.maximum(k, 1e-12) * corner_m), 0.0)
            shape = shape * (1.0 + (long_wave_gain - 1.0) * u**4 / (1.0 + u**4))
    amp = np.sqrt(shape)
    comp = {}
    for c in ("alignment_m", "cross_level_m", "vertical_m", "gauge_m"):
        x = getattr(base, c)
        comp[c] = np.fft.irfft(np.fft.rfft(x) * amp, len(x)) if np.any(x) else x
    return TrackIrregularity(base.distance_m, comp["alignment_m"], comp["cross_level_m"], comp["vertical_m"],
                             comp["gauge_m"], spectrum=f"{spectrum} (twin: level {level:.2f}, slope {slope:+.2f})",
                             seed=seed, wavelength_range_m=base.wavelength_range_m, fade_m=base.fade_m,
                             components=base.components, level_factor=level)


# --------------------------------------------------------------------------- recording


def simulate_recordings(params_list, profile, track, seeds, noise_rms_mps2=0.005, gps_jitter_mps: float = 0.15,
                        channels=TWIN_CHANNELS, sensors=None, flexes=None, fs_out_hz: float = 100.0) -> list:
    """Simulate a batch of truth vehicles along ``profile`` on one ``track``; one Recording each.

    ``sensors[i]`` = {"channel": ..., "dz_m": ..., "dx_m": ..., "gravity_gain": ...} shifts one accelerometer
    of member ``i``; ``flexes[i]`` = (f_hz, zeta, gain) adds a local mode at its carbody sensors.  The basis
    outputs of shifted sensors are recorded for every member and combined afterwards (the response is linear
    in the sensor's position, notes §1.1).
    """
    from carsway.diagnose.sensors import sensor_layout
    from carsway.model.simulation import Sensor, simulate

    n = len(params_list)
    sensors = list(sensors) if sensors is not None else [None] * n
    flexes = list(flexes) if flexes is not None else [None] * n
    noise = np.broadcast_to(np.asarray(noise_rms_mps2, float), (n,))
    lay = sensor_layout(params_list[0], channels)
    sens = []
    for s in lay.sensors:
        x, y, z = s.point_m
        sens += [Sensor(s.channel, s.body, (x, y, z), "y"), Sensor(f"{s.channel}@dx", s.body, (x + 1.0, y, z), "y"),
                 Sensor(f"{s.channel}@dz", s.body, (x, y, z + 1.0), "y")]
    res = simulate(list(params_list), profile, profile.duration_s, track=track, seed=int(seeds[0]),
                   fs_out_hz=fs_out_hz, sensors=sens, dofs="17", gravity_projection=False)
    out = []
    for i in range(n):
        r = res.member(i) if res.batch else res
        rng = np.random.default_rng(int(seeds[i]) + 7919)
        sensor = sensors[i] or {}
        chans = {}
        for s in lay.sensors:
            a = np.asarray(r.accelerations[s.channel], float)
            gain = 1.0
            if sensor.get("channel") == s.channel:
                a = a + sensor.get("dx_m", 0.0) * (np.asarray(r.accelerations[f"{s.channel}@dx"]) - a) \
                    + sensor.get("dz_m", 0.0) * (np.asarray(r.accelerations[f"{s.channel}@dz"]) - a)
                gain = sensor.get("gravity_gain", 1.0)
            roll_key = "carbody_roll_rad" if s.body == "carbody" else f"{s.body}_roll_rad"
            chans[s.channel] = a + gain * STANDARD_GRAVITY_MPS2 * np.asarray(r.states[roll_key], float)
        if flexes[i] is not None:
            from carsway.diagnose.catalogue.flexible_mode import FlexibleMode

            fx = flexes[i]
            chans = FlexibleMode().post(chans, fs_out_hz, {}, {"freq_hz": fx[0], "zeta": fx[1], "gain": fx[2]}, None)
        for k in chans:
            chans[k] = chans[k] + rng.normal(0.0, noise[i], len(chans[k]))
        g = r.gps_frame(0)
        sp = np.clip(g.speed_mps.to_numpy() + rng.normal(0.0, gps_jitter_mps, len(g)), 0.0, None)
        lat = g.latitude_deg.to_numpy() + rng.normal(0.0, 2.0, len(g)) / 111_000.0
        gps = GpsTrack(g.time_s.to_numpy(), lat, g.longitude_deg.to_numpy(), sp, np.ones(len(g), dtype=int),
                       source="twin GPS")
        out.append(Recording(fs_hz=fs_out_hz, channels=chans, gps=gps, metadata={"source": "twin"},
                             time_offset_s=float(r.time_s[0])))
    return out


def scrub(recording: Recording) -> Recording:
    """The recording with nothing but data: metadata, history and quality are dropped."""
    return Recording(fs_hz=recording.fs_hz, channels=dict(recording.channels), gps=recording.gps,
                     metadata={"source": "twin"}, time_offset_s=recording.time_offset_s)


def recording_frame(recording: Recording) -> pd.DataFrame:
    return recording.to_pandas()


def save_recording_npz(rec: Recording, path, dtype=np.float32):
    """Store a twin recording (channels, GPS track) as a compressed ``.npz``; :func:`load_recording_npz` reads it.

    Keys: ``fs_hz``, ``names``, ``data`` (channels x samples, ``dtype``), ``gps_time_s``, ``gps_lat``,
    ``gps_lon``, ``gps_speed_mps`` (the format of ``tests/data/diagnose/*.npz``).
    """
    g = rec.gps
    np.savez_compressed(path, fs_hz=rec.fs_hz, names=np.array(list(rec.channels)),
                        data=np.stack([np.asarray(v, dtype) for v in rec.channels.values()]),
                        gps_time_s=g.time_s, gps_lat=g.latitude_deg, gps_lon=g.longitude_deg,
                        gps_speed_mps=g.speed_mps)
    return path


def load_recording_npz(path, metadata=None, start_time_utc=None) -> Recording:
    """The :class:`~carsway.recording.Recording` stored by :func:`save_recording_npz` (channels as float64)."""
    z = np.load(path)
    chans = {str(k): z["data"][i].astype(float) for i, k in enumerate(z["names"])}
    t = z["gps_time_s"]
    gps = GpsTrack(t, z["gps_lat"], z["gps_lon"], z["gps_speed_mps"], np.ones(len(t), int))
    return Recording(fs_hz=float(z["fs_hz"]), channels=chans, gps=gps, metadata=dict(metadata or {}),
                     start_time_utc=start_time_utc)


# --------------------------------------------------------------------------- cases


def twin_baseline(preset: str = "original") -> VehicleParams:
    """The vehicle the twin diagnoses start from: the preset with linear yaw dampers (c2 = c1)."""
    from carsway.model.param_files import load_vehicle

    p = load_vehicle(preset)
    return p.replace(_note="twin baseline: linear yaw dampers", name=f"{p.name}-linear-yaw",
                     description=f"the {preset} preset with linear yaw dampers (second stage c2 = c1, no "
                                 "unloading): the model a diagnosis starts from",
                     **{"yaw_damper.c2_nspm": p.yaw_damper.c1_nspm})


#: File parameters a parameter-only case may mis-set (each moved by 1.3-1.8 stated uncertainties).
PARAMETER_CASES = ("secondary.lateral_stiffness_npm", "primary.longitudinal_stiffness_npm", "creep.reduction",
                   "contact.conicity", "carbody.yaw_inertia_kgm2")
#: Catalogue mechanisms a twin can hide (the aerodynamic load needs a force input the simulation lacks).
MECHANISM_CASES = ("yaw_damper_unloading", "damper_series_stiffness", "conicity", "creep_saturation", "bump_stop",
                   "flexible_mode", "accelerometer", "track_shape")
#: Changes outside the catalogue.
OUTSIDE_CASES = {"failed lateral damper": {"lateral_damper.c1_nspm": 0.15},
                 "broken anti-roll bar": {"secondary.anti_roll_stiffness_nmprad": 0.05},
                 "stiff air springs": {"secondary.lateral_stiffness_npm": 3.0}}
#: The file parameters each hidden mechanism of :func:`_mechanism` moves (far beyond their stated
#: uncertainty): calling one of them mis-set in such a case is the right parameter, not a wrong one.
MECHANISM_FILE_PARAMETERS = {
    "yaw_damper_unloading": {"yaw_damper.unloading_velocity_mps", "yaw_damper.c2_nspm"},
    "damper_series_stiffness": {"yaw_damper.series_stiffness_npm"},
    "conicity": {"contact.conicity", "contact.conicity_at_reference"},
    "creep_saturation": {"creep.reduction", "creep.friction_coefficient"},
    "bump_stop": {"bump_stop.gap_m", "bump_stop.stiffness_npm"}}
#: The main parameter of each hidden mechanism, scored against the diagnosis.
MAIN_PARAMETER = {"yaw_damper_unloading": "unloading_velocity_mps", "damper_series_stiffness": "series_stiffness_npm",
                  "conicity": "conicity", "creep_saturation": "creep_scale", "bump_stop": "gap_m",
                  "flexible_mode": "freq_hz", "track_shape": "long_wave_gain"}


def _logu(rng, lo, hi):
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def _jitter(p: VehicleParams, rng, frac: float = 0.4) -> VehicleParams:
    """Small deviations (a fraction of the stated uncertainty) of the influential parameters: no two vehicles agree."""
    ch = {}
    for d in PARAMETER_CASES:
        u = p.uncertainty(d) or 0.0
        ch[d] = p.get(d) * float(np.clip(1.0 + frac * u * rng.normal(), 1 - 2 * frac * u, 1 + 2 * frac * u))
    return p.replace(_note="twin: small deviation", **ch)


def _mechanism(key: str, p: VehicleParams, rng, channels, low_conicity: bool = False) -> tuple:
    """Truth parameters, values, sensor change, local mode and track change for one hidden mechanism."""
    sensor, flex, track = {}, None, {}
    if key == "yaw_damper_unloading":
        vu, r = _logu(rng, 2.5e-3, 6e-3), _logu(rng, 0.002, 0.03)
        p = p.replace(**{"yaw_damper.unloading_velocity_mps": vu, "yaw_damper.c2_nspm": r * p.yaw_damper.c1_nspm})
        vals = {"unloading_velocity_mps": vu, "c2_ratio": r}
    elif key == "damper_series_stiffness":
        ks = _logu(rng, 3e6, 10e6)
        p = p.replace(**{"yaw_damper.series_stiffness_npm": ks})
        vals = {"series_stiffness_npm": ks}
    elif key == "conicity":
        f = _logu(rng, 0.45, 0.65) if (low_conicity or rng.random() < 0.5) else _logu(rng, 1.7, 2.5)
        lam = p.contact.conicity * f
        p = p.replace(**{"contact.conicity": lam, "contact.conicity_at_reference": max(p.contact.conicity_at_reference, lam)})
        vals = {"conicity": lam}
    elif key == "creep_saturation":
        s, mu = _logu(rng, 0.3, 0.5), float(rng.uniform(0.12, 0.25))
        p = p.replace(**{"creep.reduction": p.creep.reduction * s, "creep.friction_coefficient": mu})
        vals = {"creep_scale": s, "friction": mu}
    elif key == "bump_stop":
        g, k = float(rng.uniform(0.005, 0.008)), _logu(rng, 2e6, 6e6)
        p = p.replace(**{"bump_stop.gap_m": g, "bump_stop.stiffness_npm": k})
        vals = {"gap_m": g, "stiffness_npm": k}
    elif key == "flexible_mode":
        flex = (float(rng.uniform(7, 12)), float(rng.uniform(0.02, 0.05)), float(rng.uniform(0.3, 1.0)))
        vals = {"freq_hz": flex[0], "zeta": flex[1], "gain": flex[2]}
    elif key == "accelerometer":
        ch = channels[int(rng.integers(len(channels)))]
        kind = int(rng.integers(3))
        if kind == 0:
            sensor = {"channel": ch, "dz_m": float(rng.choice([-1, 1]) * rng.uniform(0.5, 1.0))}
        elif kind == 1:
            sensor = {"channel": ch, "dx_m": float(rng.choice([-1, 1]) * rng.uniform(2.0, 4.0))}
        else:
            sensor = {"channel": ch, "gravity_gain": 0.0}
        vals = dict(sensor)
        key = f"accelerometer:{ch}"
    elif key == "track_shape":
        track = {"long_wave_gain": _logu(rng, 3.0, 6.0), "corner_m": float(rng.uniform(50.0, 80.0))}
        vals = dict(track)
    else:  # pragma: no cover
        raise KeyError(key)
    return p, vals, sensor, flex, track, key


def make_case(kind: str, seed: int, baseline: VehicleParams, channels=TWIN_CHANNELS, which=None) -> dict:
    """A truth for one twin experiment (the scorer's view) and what the recording generator needs."""
    rng = np.random.default_rng(seed)
    p = _jitter(baseline, rng)
    track = {"level": _logu(rng, 0.6, 1.8), "slope": float(rng.uniform(-0.3, 0.3)), "seed": int(seed)}
    mechs, values, sensor, flex = (), {}, {}, None
    if kind == "parameter":
        d = which or PARAMETER_CASES[int(rng.integers(len(PARAMETER_CASES)))]
        u = baseline.uncertainty(d)
        f = (1 + u * rng.uniform(1.3, 1.8)) ** (1 if rng.random() < 0.5 else -1)
        lo, hi = param_range(d)
        if (lo is not None and baseline.get(d) * f < lo) or (hi is not None and baseline.get(d) * f > hi):
            f = 1.0 / f  # the other way: creep reduction 0.665 moved up 1.7 uncertainties would pass 1
        p = p.replace(**{d: baseline.get(d) * f})
        values = {d: baseline.get(d) * f}
    elif kind in ("mechanism", "pair"):
        keys = [which] if (kind == "mechanism" and which) else list(which or [])
        if not keys:
            pool = [k for k in MECHANISM_CASES if k not in ("flexible_mode", "accelerometer", "track_shape")] \
                if kind == "pair" else list(MECHANISM_CASES)
            keys = list(rng.choice(pool, size=2 if kind == "pair" else 1, replace=False))
        names = []
        for k in keys:
            # two at once as in the study: unloading yaw dampers with a worn, low conicity (study §3.1)
            p, vals, s, fx, tr, name = _mechanism(str(k), p, rng, channels, low_conicity=kind == "pair")
            sensor, flex = sensor or s, flex or fx
            track.update(tr)
            values.update({f"{name}.{a}": b for a, b in vals.items()})
            names.append(name)
        mechs = tuple(names)
    elif kind == "outside":
        name = which or list(OUTSIDE_CASES)[int(rng.integers(len(OUTSIDE_CASES)))]
        ch = {d: baseline.get(d) * f for d, f in OUTSIDE_CASES[name].items()}
        p = p.replace(**ch)
        values = {"outside": name, **ch}
        mechs = (f"outside:{name}",)
    elif kind != "null":
        raise KeyError(kind)
    truth = TwinTruth(case=f"{kind}-{seed}", kind=kind, mechanisms=mechs, values=values, params=p, track=track,
                      sensor=sensor, noise_rms_mps2=float(_logu(rng, 0.003, 0.01)), seed=int(seed))
    return {"truth": truth, "flex": flex}


def simulate_cases(cases, profile, track_seed: int, fs_out_hz: float = 100.0) -> list[Recording]:
    """Recordings of a batch of cases on one track realisation (each case's level/slope differ: one batch per track)."""
    out = [None] * len(cases)
    groups = {}
    for i, c in enumerate(cases):
        t = c["truth"].track
        groups.setdefault((t["level"], t["slope"], t.get("long_wave_gain", 1.0), t.get("corner_m", 60.0)), []).append(i)
    length = profile.duration_s * float(np.max(profile.speed_mps)) + 600.0
    for (lev, slope, g, corner), idx in groups.items():
        trk = truth_track(length, "tbt3352", lev, slope, seed=track_seed, long_wave_gain=g, corner_m=corner)
        recs = simulate_recordings([cases[i]["truth"].params for i in idx], profile, trk,
                                   seeds=[cases[i]["truth"].seed for i in idx],
                                   noise_rms_mps2=[cases[i]["truth"].noise_rms_mps2 for i in idx],
                                   sensors=[cases[i]["truth"].sensor for i in idx],
                                   flexes=[cases[i]["flex"] for i in idx], fs_out_hz=fs_out_hz)
        for i, r in zip(idx, recs):
            out[i] = scrub(r)
    return out


def run_case(recording: Recording, baseline, config=None):
    """Diagnose one twin recording blind: only the recording and the baseline vehicle pass."""
    from carsway.diagnose.diagnosis import diagnose

    return diagnose(scrub(recording), baseline, config)


# --------------------------------------------------------------------------- scores


def score(truth: TwinTruth, diag) -> dict:
    """How the diagnosis did against the truth (one row of the twin-suite table)."""
    named = [n["key"] for n in diag.named] if diag.outcome == "mechanism" else []
    confident = diag.outcome == "mechanism" and diag.verdict.confidence in ("high", "moderate")
    truth_keys = [k for k in truth.mechanisms if not k.startswith("outside:")]
    row = {"case": truth.case, "kind": truth.kind, "truth": "+".join(truth.mechanisms) or "-",
           "outcome": diag.outcome, "named": "+".join(named) or "-", "confidence": diag.verdict.confidence,
           "misfit_before_db": diag.misfit_before_db, "misfit_after_db": diag.misfit_after_db,
           "time_s": diag.timings.get("total", float("nan"))}
    if truth.kind in ("mechanism", "pair"):
        row["right"] = bool(truth_keys) and all(k in named for k in truth_keys)
        row["wrong_name"] = confident and any(k not in truth_keys for k in named)
    else:
        row["right"] = diag.outcome != "mechanism"
        row["wrong_name"] = confident
    row["mis_set"] = ";".join(m["parameter"] for m in diag.verdict.mis_set) or "-"
    changed = changed_parameters(truth.kind, truth.values, row["truth"])
    if changed:
        row["mis_set_found"] = any(m["parameter"] in changed for m in diag.verdict.mis_set)
    errs = []
    for k in truth_keys:
        main = MAIN_PARAMETER.get(k)
        for n in diag.named:
            if n["key"] == k and main and main in n["parameters"]:
                t = truth.values.get(f"{k}.{main}")
                if t:
                    errs.append(n["parameters"][main] / t - 1.0)
    row["parameter_error"] = float(np.max(np.abs(errs))) if errs else float("nan")
    b, a = row["misfit_before_db"], row["misfit_after_db"]
    row["misfit_ratio"] = a / b if b and np.isfinite(a) and np.isfinite(b) and b > 0 else float("nan")
    return row


def changed_parameters(kind: str, values, truth: str = "") -> set:
    """The file parameters a truth moved beyond their stated uncertainty: the parameter-only case's one, the
    outside case's (``values``: the truth's values, or their ``str`` as a suite CSV holds them) and those
    the hidden mechanisms of a mechanism or pair case move (``truth``: their keys joined by "+",
    :data:`MECHANISM_FILE_PARAMETERS`; a creep saturation is a creep reduction far off).  Nothing else moves
    one that far (``_jitter``: at most 0.8 uncertainties), so any other parameter called mis-set is a
    wrong one."""
    import ast

    if kind in ("mechanism", "pair"):
        return set().union(*(MECHANISM_FILE_PARAMETERS.get(k, set()) for k in str(truth).split("+")))
    if kind not in ("parameter", "outside"):
        return set()
    if isinstance(values, str):
        try:
            values = ast.literal_eval(values)
        except (ValueError, SyntaxError):
            return set()
    if not isinstance(values, dict):
        return set()
    return {k for k in values if k != "outside" and "." in k}


def _wrong_mis_set(g: pd.DataFrame, kind: str, confident: bool = False):
    """Cases of ``g`` that call a parameter mis-set that the truth did not move: on a null, mechanism or pair
    case any; on a parameter-only or outside case one whose moved parameter is not among them
    (``confident``: only those with high or moderate confidence)."""
    if "mis_set" not in g or g["mis_set"].isna().all():
        return "-"
    named = g["mis_set"].fillna("-").astype(str) != "-"
    if confident:
        named &= g["confidence"].isin(("high", "moderate")) if "confidence" in g else False
    if kind in ("parameter", "outside"):
        found = _mis_set_found(g, kind)
        return "-" if found is None else int((named & ~found).sum())
    if kind in ("mechanism", "pair") and "truth" in g:
        # wrong where a parameter called mis-set is not one the hidden mechanisms move
        own = [changed_parameters(kind, None, t) for t in g["truth"]]
        listed = [set(str(m).split(";")) - {"-"} for m in g["mis_set"].fillna("-")]
        named &= pd.Series([bool(b - a) for a, b in zip(own, listed)], index=g.index)
    return int(named.sum())


def _mis_set_found(g: pd.DataFrame, kind: str):
    """Whether each case's moved parameter is among its mis-set ones, as booleans (``mis_set_found`` from
    rows, or read back from a CSV as "True"; for outside cases of runs before the column was kept for them,
    made from ``truth_values`` and ``mis_set``); None where that cannot be told."""
    if (kind == "outside" and "truth_values" in g and "mis_set" in g and g["mis_set"].notna().any()
            and g["truth_values"].map(lambda v: isinstance(v, (str, dict))).all()):
        moved = [changed_parameters(kind, v) for v in g["truth_values"]]
        listed = [set(str(m).split(";")) for m in g["mis_set"].fillna("-")]
        return pd.Series([bool(a & b) for a, b in zip(moved, listed)], index=g.index)
    if "mis_set_found" not in g or (kind == "outside" and g["mis_set_found"].isna().all()):
        return pd.Series(False, index=g.index) if kind == "parameter" else None
    return g["mis_set_found"].astype(str) == "True"


def score_table(rows) -> pd.DataFrame:
    """Per kind: cases, right, outcomes, wrong names, median parameter error, median misfit after/before.

    "right" is: the true mechanism(s) named (mechanism, pair), and no mechanism named (null, parameter,
    outside); for a null case "nothing missing" is the fully right answer and "unexplained" a false
    discovery without a false name.  "mis-set named" counts the parameter-only and outside cases whose
    moved file parameter (:func:`changed_parameters`) is among the diagnosis' mis-set parameters; "wrong
    mis-set" the cases of any kind that call a parameter mis-set which the truth did not move (on a
    parameter-only or outside case: without the moved one; on a mechanism or pair case: one its
    mechanisms do not move; "-" for rows scored before the ``mis_set`` column), and "confident wrong mis-set" those of them with high or moderate confidence.  A mis-set
    call is a statement about the cause, so a wrong one is as wrong as a wrong name.
    "right where visible" counts, of the mechanism and pair cases whose baseline misfits the recording
    beyond the noise at all (misfit before > 0 dB), those named right: where the baseline fits within
    noise the hidden mechanism left no trace a diagnosis could follow, and "nothing missing" is what the
    recording says.
    """
    df = pd.DataFrame(rows)
    out = []
    for kind, g in df.groupby("kind", sort=False):
        vis = g[g["misfit_before_db"] > 0] if kind in ("mechanism", "pair") and "misfit_before_db" in g else None
        out.append({"kind": kind, "cases": len(g), "right": f"{int(g['right'].sum())}/{len(g)}",
                    "right where visible": "-" if vis is None else f"{int(vis['right'].sum())}/{len(vis)}",
                    "nothing missing": int((g["outcome"] == "nothing_missing").sum()),
                    "unexplained": int((g["outcome"] == "unexplained").sum()),
                    "confident wrong name": int(g["wrong_name"].sum()),
                    "mis-set named": _mis_set_named(g, kind),
                    "wrong mis-set": _wrong_mis_set(g, kind),
                    "confident wrong mis-set": _wrong_mis_set(g, kind, confident=True),
                    "median parameter error": float(np.nanmedian(g["parameter_error"])) if g["parameter_error"].notna().any() else float("nan"),
                    "median misfit after/before": float(np.nanmedian(g["misfit_ratio"]))
                    if g["misfit_ratio"].notna().any() else float("nan"),
                    "mean time [s]": float(np.nanmean(g["time_s"]))})
    return pd.DataFrame(out)


def _mis_set_named(g: pd.DataFrame, kind: str) -> str:
    found = _mis_set_found(g, kind) if kind in ("parameter", "outside") else None
    return "-" if found is None else f"{int(found.sum())}/{len(g)}"
