"""Nonlinear time-domain simulation: ``simulate()`` and its result.

``simulate(params, speed, duration_s, track=...)`` runs the nonlinear model
of :mod:`carsway.model.nonlinear` (bilinear Maxwell yaw and lateral dampers,
bump stops, saturating creep, nonlinear contact geometry, flange contact)
over a track irregularity (synthesised from a published spectrum with a
seed, read from a file, or none) at a constant speed or along a speed
profile, for one vehicle or a batch of parameter variants integrated
together.  It returns accelerations as floor- and frame-mounted
accelerometers record them, damper piston velocities and forces and
wheelset displacements; :meth:`SimulationResult.write_log` writes them in
the layout ``carsway analyze`` reads (docs/model.md).

Conventions: the vehicle runs in +x; the track coordinate of the rear
wheelset is ``start_distance_m`` at t = 0.  Lateral accelerometers measure
``a_y + g phi`` (the specific force along the tilted carbody y axis) unless
``gravity_projection=False``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from carsway.errors import DataQualityWarning, ParameterError
from carsway.model.integrator import integrate
from carsway.model.nonlinear import PRESCRIBED_DOFS, NonlinearModel
from carsway.model.param_files import load_vehicle
from carsway.model.params import STANDARD_GRAVITY_MPS2, VehicleParams
from carsway.model.speed_profile import SpeedProfile
from carsway.model.vehicle import BOGIES, WHEELSETS, bogie_x, build_assembly
from carsway.model.elements import Attachment

#: Synthesised tracks are this long (or a multiple): the same seed gives the same track for any duration.
SYNTH_BLOCK_M = 10_000.0
#: Carbody floor height above top of rail [m] for the default accelerometers (EMU floors 1.25-1.3 m; assumed).
DEFAULT_FLOOR_HEIGHT_M = 1.3


@dataclass(frozen=True)
class Sensor:
    """An accelerometer: canonical channel name, body, mounting point (vehicle frame) and axis."""

    name: str
    body: str
    point_m: tuple[float, float, float]
    axis: str


def default_sensors(params: VehicleParams, floor_height_m: float = DEFAULT_FLOOR_HEIGHT_M) -> list[Sensor]:
    """Floor accelerometers above each bogie centre and at mid-car, frame accelerometers at the bogie centres.

    As in the study's tests (study §2.1, Fig. 14: "on the carbody floor,
    directly above the centre of the bogie").
    """
    bx = bogie_x(params)
    out = []
    for pos, x in (("front", bx["bogie_front"]), ("rear", bx["bogie_rear"]), (None, 0.0)):
        for axis in ("y", "z"):
            name = f"carbody_{pos}_{axis}" if pos else f"carbody_{axis}"
            out.append(Sensor(name, "carbody", (x, 0.0, floor_height_m), axis))
    for b, x in bx.items():
        pos = b.split("_")[1]
        for axis in ("y", "z"):
            out.append(Sensor(f"bogie_{pos}_{axis}", b, (x, 0.0, params.bogie.cg_height_m), axis))
    return out


@dataclass(frozen=True)
class SimulationResult:
    """Output of :func:`simulate`.

    Arrays are 1-D (time) for a single vehicle and 2-D (member, time) for a batch.

    Attributes
    ----------
    vehicles : tuple of str
    time_s : ndarray (n,)
    fs_hz : float
    speed_mps, distance_m : ndarray
        Speed and track position of the carbody centre.
    accelerations : dict
        Canonical channel name -> acceleration [m/s^2].
    states : dict
        ``<damper>_velocity_mps`` (end-to-end relative velocity, what a displacement transducer across
        the damper measures), ``<damper>_piston_velocity_mps`` (internal, after the series stiffness),
        ``<damper>_force_n``, ``wheelset_<i>_y_m`` (relative to the track),
        ``wheelset_<i>_yaw_rad``, ``carbody_y_m``, ``carbody_yaw_rad``, ``carbody_roll_rad``, ``bogie_<pos>_y_m`` ...
    final_state : ndarray (members, n_state)
        State at the end (to continue a run, e.g. speed stepping).
    metadata : dict
    """

    vehicles: tuple
    time_s: np.ndarray
    fs_hz: float
    speed_mps: np.ndarray
    distance_m: np.ndarray
    accelerations: dict
    states: dict
    final_state: np.ndarray
    metadata: dict = field(default_factory=dict)
    batch: bool = False

    def member(self, i: int = 0) -> "SimulationResult":
        """The result of batch member ``i`` with 1-D arrays."""
        if not self.batch:
            return self
        pick = lambda d: {k: v[i] for k, v in d.items()}  # noqa: E731
        md = dict(self.metadata, vehicle=self.vehicles[i])
        return SimulationResult((self.vehicles[i],), self.time_s, self.fs_hz, self.speed_mps[i], self.distance_m[i],
                                pick(self.accelerations), pick(self.states), self.final_state[i:i + 1], md, False)

    def to_pandas(self, member: int = 0) -> pd.DataFrame:
        """``time_s`` plus one column per acceleration channel [m/s^2]."""
        r = self.member(member)
        return pd.DataFrame({"time_s": r.time_s, **r.accelerations})

    def states_frame(self, member: int = 0) -> pd.DataFrame:
        r = self.member(member)
        return pd.DataFrame({"time_s": r.time_s, "speed_mps": r.speed_mps, "distance_m": r.distance_m, **r.states})

    def gps_frame(self, member: int = 0, latitude0_deg: float = 30.0, longitude0_deg: float = 114.0) -> pd.DataFrame:
        """1 Hz GPS fixes of a straight north-bound line starting at ``latitude0_deg``.

        The track distance becomes latitude with the meridian arc length per
        degree ``111132.954 - 559.822 cos 2phi + 1.175 cos 4phi`` m (WGS 84),
        so latitude reflects position as in the study's field test (§4).
        """
        r = self.member(member)
        t = np.arange(0.0, r.time_s[-1] + 1e-9, 1.0) if len(r.time_s) else np.zeros(0)
        s = np.interp(t, r.time_s, r.distance_m)
        phi = np.radians(latitude0_deg)
        m_per_deg = 111132.954 - 559.822 * np.cos(2 * phi) + 1.175 * np.cos(4 * phi)
        return pd.DataFrame({"time_s": t, "latitude_deg": latitude0_deg + s / m_per_deg,
                             "longitude_deg": np.full(len(t), float(longitude0_deg)),
                             "speed_mps": np.interp(t, r.time_s, r.speed_mps)})

    def to_recording(self, member: int = 0, latitude0_deg: float = 30.0, longitude0_deg: float = 114.0):
        """A :class:`carsway.recording.Recording` with the accelerations and a GPS track."""
        from carsway.recording import GpsTrack, Recording

        r = self.member(member)
        g = r.gps_frame(0, latitude0_deg, longitude0_deg)
        gps = GpsTrack(g.time_s.to_numpy(), g.latitude_deg.to_numpy(), g.longitude_deg.to_numpy(),
                       g.speed_mps.to_numpy(), np.ones(len(g), dtype=int), source="carsway simulate")
        md = {"vehicle": r.vehicles[0], "source": "carsway simulate", "sensor_position": "floor above bogie centres"}
        rec = Recording(fs_hz=r.fs_hz, channels={k: np.asarray(v, float) for k, v in r.accelerations.items()},
                        gps=gps, metadata=md, time_offset_s=float(r.time_s[0]) if len(r.time_s) else 0.0)
        return rec.with_history(f"simulated by carsway ({r.metadata.get('summary', '')})")

    def write_log(self, out_dir, member: int = 0, force: bool = False, latitude0_deg: float = 30.0,
                  longitude0_deg: float = 114.0) -> dict:
        """Write ``log.parquet``, ``gps.csv`` and ``states.parquet`` into ``out_dir`` (docs/model.md)."""
        from carsway.model.sim_output import write_simulation_log

        return write_simulation_log(self.member(member), out_dir, force=force, latitude0_deg=latitude0_deg,
                                    longitude0_deg=longitude0_deg)


def _as_params_list(params) -> tuple[list[VehicleParams], bool]:
    if isinstance(params, (VehicleParams, str, Path)):
        return [load_vehicle(params)], False
    lst = [load_vehicle(p) for p in params]
    if not lst:
        raise ParameterError("simulate: empty list of vehicles")
    return lst, True


def _speeds(speed, n_members, duration_s) -> tuple[SpeedProfile | None, np.ndarray | None, bool]:
    if isinstance(speed, SpeedProfile):
        return speed, None, False
    v = np.atleast_1d(np.asarray(speed, dtype=float))
    if v.ndim != 1 or v.size == 0:
        raise ParameterError("speed must be a number, a list (one per batch member) or a SpeedProfile")
    bad = ~np.isfinite(v) | (v <= 0)
    if bad.any():
        raise ParameterError(
            f"speed {v[bad][0]!r} m/s is not positive; the creep forces scale with 1/V, so a "
            "simulation needs V > 0 (a recorded profile with stops is clamped, see min_speed_mps)")
    if duration_s is None or not (np.isfinite(duration_s) and duration_s > 0):
        raise ParameterError(f"duration_s must be positive, got {duration_s!r}")
    return None, v, v.size > 1


def _resolve_track(track, length_m, seed, level_factor):
    from carsway.model import track as trk

    if track is None or (isinstance(track, str) and track in ("none", "smooth", "")):
        return None
    if isinstance(track, trk.TrackIrregularity):
        return track.scaled(level_factor) if level_factor != 1.0 else track
    if isinstance(track, str) and track in trk.SPECTRA:
        # A fixed length (multiples of 10 km) so that one seed gives the same track whatever the duration.
        length = SYNTH_BLOCK_M * np.ceil(length_m / SYNTH_BLOCK_M)
        return trk.synthesize_irregularity(length, dx_m=0.25, spectrum=track, seed=seed, level_factor=level_factor)
    path = Path(track)
    if path.exists():
        t = trk.TrackIrregularity.read_csv(path)
        return t.scaled(level_factor) if level_factor != 1.0 else t
    raise ParameterError(
        f"track {track!r} is neither a spectrum ({', '.join(trk.SPECTRA)}), 'none', nor an irregularity file")


def simulate(params, speed, duration_s: float | None = None, *, track="tbt3352", seed: int = 0,
             fs_out_hz: float = 100.0, dt_s: float | None = None, sensors: Sequence[Sensor] | None = None,
             dofs: str = "23", initial_offset_m: float = 0.0, initial_state: np.ndarray | None = None,
             level_factor: float = 1.0, gravity_projection: bool = True, start_distance_m: float = 0.0,
             min_speed_mps: float = 3.0, t0_s: float = 0.0) -> SimulationResult:
    """Simulate the nonlinear vehicle model in the time domain.

    Parameters
    ----------
    params : VehicleParams, preset name, path, or a sequence of them
        One vehicle, or a batch of parameter variants integrated together.
    speed : float, sequence of float, or SpeedProfile
        Constant speed [m/s] (one per batch member if a sequence) or a
        speed profile shared by all members.
    duration_s : float, optional
        Simulated time [s]; default: the profile's duration.
    track : str, TrackIrregularity, path or None
        ``"tbt3352"``, ``"german-low"``, ``"german-high"`` (synthesised with
        ``seed``), an irregularity CSV, a TrackIrregularity, or None / "none"
        for a smooth track.
    seed : int
        Seed of the synthesised irregularity (reproducible).
    fs_out_hz : float
        Output sample rate [Hz]; the internal step is ``1 / (k fs_out_hz)``.
    dt_s : float, optional
        Upper bound of the internal step [s] (default: 5 ms, smaller at low speed).
    sensors : sequence of Sensor, optional
        Accelerometers (default :func:`default_sensors`).
    dofs : {"23", "17"}
        With vertical carbody/bogie DOFs (z channels) or lateral only.
    initial_offset_m : float
        Initial lateral displacement of every wheelset [m] (e.g. 6 mm for a critical-speed run).
    initial_state : ndarray, optional
        Full initial state (members, n_state), e.g. ``final_state`` of a previous run.
    level_factor : float
        Scales the track irregularity amplitudes.
    gravity_projection : bool
        Lateral accelerometers also sense ``g phi`` of their body's roll.
    start_distance_m : float
        Track coordinate of the rear wheelset at t = 0.
    min_speed_mps : float
        Profile speeds below this are clamped (warned), the creep model being invalid near standstill.
    t0_s : float
        Time stamp of the first sample.

    Returns
    -------
    SimulationResult

    Raises
    ------
    ParameterError
        A speed of zero or less, a non-positive duration, an unknown track.
    ConvergenceError
        The integration diverged or a wheelset left the track (message names time and state).
    """
    plist, batch = _as_params_list(params)
    profile, vconst, batch_speed = _speeds(speed, len(plist), duration_s)
    if batch_speed and len(plist) == 1:
        plist = plist * len(vconst)
    if vconst is not None and len(vconst) not in (1, len(plist)):
        raise ParameterError(f"{len(vconst)} speeds for {len(plist)} vehicles; give one speed or one per vehicle")
    batch = batch or batch_speed
    if profile is not None and duration_s is None:
        duration_s = profile.duration_s
    if not (np.isfinite(fs_out_hz) and fs_out_hz > 0):
        raise ParameterError(f"fs_out_hz must be positive, got {fs_out_hz!r}")
    model = NonlinearModel(plist, dofs)
    bsz = len(plist)
    # --- time grid and speed --------------------------------------------------------
    t_out = np.arange(int(np.floor(duration_s * fs_out_hz + 1e-9)) + 1) / fs_out_hz
    if profile is not None:
        v_out = profile.at(t_out + t0_s)
    else:
        v_out = np.broadcast_to(vconst, (bsz,)) if vconst.size > 1 else np.full(1, vconst[0])
    v_low = float(np.percentile(np.atleast_1d(v_out), 5))
    h_max = _step_limit(model, max(v_low, min_speed_mps), dt_s)
    sub = int(np.ceil(1.0 / (fs_out_hz * h_max) - 1e-9))
    h = 1.0 / (fs_out_hz * sub)
    n_steps = (len(t_out) - 1) * sub
    t_step = np.arange(n_steps + 1) * h
    if profile is not None:
        v_step = profile.at(t_step + t0_s)[None, :].repeat(bsz, 0)
    else:
        v_step = np.broadcast_to(np.broadcast_to(vconst, (bsz,))[:, None], (bsz, n_steps + 1)).copy()
    low = v_step < min_speed_mps
    if low.any():
        warnings.warn(f"speed profile below {min_speed_mps} m/s for {low.mean() * 100:.1f} % of the time; "
                      f"clamped to {min_speed_mps} m/s (the creep model is not valid near standstill)",
                      DataQualityWarning, stacklevel=2)
        v_step = np.maximum(v_step, min_speed_mps)
    dist = start_distance_m + np.concatenate(
        [np.zeros((bsz, 1)), np.cumsum(0.5 * (v_step[:, 1:] + v_step[:, :-1]) * h, axis=1)], axis=1)
    # --- track input -----------------------------------------------------------------
    lc_lt = plist[0].geometry.bogie_half_distance_m + plist[0].geometry.half_wheelbase_m
    trk = _resolve_track(track, float(dist.max()) + 2 * lc_lt + 60.0, seed, level_factor)
    inputs = _track_inputs(model, trk, dist + lc_lt, v_step)
    # --- initial state and outputs ----------------------------------------------------
    x0 = np.zeros((bsz, model.n_state))
    if initial_state is not None:
        x0[:] = np.asarray(initial_state, dtype=float).reshape(-1, model.n_state)
    x0[:, model.iy] += initial_offset_m
    sens = list(sensors) if sensors is not None else default_sensors(plist[0])
    rec = _Recorder(model, plist[0], sens, len(t_out), gravity_projection, inputs)
    labels = [p.name for p in plist]
    xf = integrate(model, x0, h, n_steps, v_step, lambda k: {kk: vv[..., k] for kk, vv in inputs.items()},
                   sub, rec, labels=labels, t0=t0_s, input_arrays=inputs)
    v_res = v_step[:, ::sub]
    d_res = dist[:, ::sub] + lc_lt  # carbody centre
    acc, states = rec.result()
    md = {"dofs": dofs, "dt_s": h, "substeps": sub, "track": getattr(trk, "spectrum", None) if trk else "none",
          "seed": seed, "level_factor": level_factor, "gravity_projection": gravity_projection,
          "sensors": {s.name: {"body": s.body, "point_m": list(s.point_m), "axis": s.axis} for s in sens},
          "summary": _summary(plist, vconst, profile, duration_s, trk)}
    if not batch:
        acc = {k: v[0] for k, v in acc.items()}
        states = {k: v[0] for k, v in states.items()}
        v_res, d_res = v_res[0], d_res[0]
    return SimulationResult(tuple(labels), t_out + t0_s, float(fs_out_hz), v_res, d_res, acc, states, xf,
                            dict(md, vehicle=labels[0] if not batch else labels), batch)


def _summary(plist, vconst, profile, duration_s, trk):
    sp = "profile" if profile is not None else ",".join(f"{v * 3.6:.0f}" for v in np.atleast_1d(vconst)) + " km/h"
    return f"{','.join(p.name for p in plist)} at {sp}, {duration_s:g} s, track {getattr(trk, 'spectrum', 'none')}"


def _step_limit(model, v_low, dt_s):
    """Largest internal step [s]: 5 ms, or less where the explicit creep remainder could be stiff."""
    rate = max(float(np.max(2 * model.f22[:, 0] / (v_low * model.mass[:, model.iy[0]]))),
               float(np.max(2 * model.f11[:, 0] * model.b[:, 0] ** 2 / (v_low * model.mass[:, model.ipsi[0]]))))
    h = min(0.005, 1.0 / rate)
    if dt_s is not None:
        if not (np.isfinite(dt_s) and dt_s > 0):
            raise ParameterError(f"dt_s must be positive, got {dt_s!r}")
        h = min(h, dt_s)
    return max(h, 2e-4)


def _track_inputs(model, trk, rear_to_centre, v_step) -> dict:
    """Per-step remainder inputs (B, ..., n_steps + 1) from the irregularity at each wheelset."""
    bsz, nk = v_step.shape
    xw = model.wheelset_x  # relative to the carbody centre
    pos = rear_to_centre[:, :, None] + xw[None, None, :]  # (B, K, 4) track coordinate of each wheelset
    zeros = np.zeros((bsz, 4, nk))
    if trk is None:
        y, roll, roll_rate, z, z_rate = zeros, zeros, zeros, zeros, zeros
    else:
        val = trk.at(pos, outside="zero")
        slope = trk.slope_at(pos, outside="zero")
        two_b = 2.0 * model.b[:, 0][:, None, None]
        tr = lambda a: np.moveaxis(a, 2, 1)  # noqa: E731  (B, K, 4) -> (B, 4, K)
        y = tr(val["alignment_m"])
        roll = tr(val["cross_level_m"] / two_b)
        roll_rate = tr(slope["cross_level_slope"] * v_step[:, :, None] / two_b)
        z = tr(val["vertical_m"])
        z_rate = tr(slope["vertical_slope"] * v_step[:, :, None])
    # Prescribed wheelset vertical and roll motion through the primary suspension.
    qp = np.empty((bsz, len(PRESCRIBED_DOFS), nk))
    qpd = np.empty_like(qp)
    qp[:, 0::2], qp[:, 1::2] = z, roll
    qpd[:, 0::2], qpd[:, 1::2] = z_rate, roll_rate
    force = -(np.einsum("bnp,bpk->bnk", model.k_prescribed, qp) + np.einsum("bnp,bpk->bnk", model.c_prescribed, qpd))
    return {"y_track": y, "roll_track": roll, "roll_rate_track": roll_rate,
            "prescribed_accel": force / model.mass[:, :, None]}


class _Recorder:
    """Collects accelerations and states at the output steps."""

    def __init__(self, model, params, sensors, n_out, gravity_projection, inputs):
        self.model = model
        self.inputs = inputs
        asm = build_assembly(params, contact=False)
        cols = [asm.dof_names.index(d) for d in model.dof_names]
        if model.dofs == "17":  # no vertical DOFs: vertical channels would be zero, not measured
            sensors = [s for s in sensors if s.axis == "y"]
        rows, grav = [], []
        for s in sensors:
            if s.axis not in ("y", "z"):
                raise ParameterError(f"sensor {s.name}: axis must be 'y' or 'z'")
            t = asm.point_rows(Attachment(s.body, tuple(s.point_m)))[:, cols]
            rows.append(t["xyz".index(s.axis)])
            g = np.zeros(model.n)
            roll = f"{s.body}.roll"
            if s.axis == "y" and gravity_projection and roll in model.dof_names:
                g[model.dof_names.index(roll)] = STANDARD_GRAVITY_MPS2
            grav.append(g)
        self.names = [s.name for s in sensors]
        self.sel = np.array(rows).reshape(len(rows), model.n)
        self.grav = np.array(grav).reshape(len(grav), model.n)
        bsz = len(model.params)
        self.acc = np.zeros((bsz, len(self.names), n_out))
        m = model
        self.rel = np.zeros((bsz, m.m, n_out))
        self.piston = np.zeros((bsz, m.m, n_out))
        self.force = np.zeros((bsz, m.m, n_out))
        dof_out = ["carbody.y", "carbody.roll", "carbody.yaw"] + [f"{b}.{d}" for b in BOGIES for d in ("y", "roll", "yaw")]
        self._ws_idx = np.concatenate([m.iy, m.ipsi, [m.index(d) for d in dof_out]])
        self._ws_names = ([f"{w}_y_m" for w in WHEELSETS] + [f"{w}_yaw_rad" for w in WHEELSETS]
                          + ["carbody_y_m", "carbody_roll_rad", "carbody_yaw_rad"]
                          + [f"{b}_{d}" for b in BOGIES for d in ("y_m", "roll_rad", "yaw_rad")])
        self.ws = np.zeros((bsz, len(self._ws_idx), n_out))
        self.i = 0

    def __call__(self, k, x, xdot):
        m = self.model
        n = m.n
        i = self.i
        self.acc[:, :, i] = xdot[:, n:2 * n] @ self.sel.T + x[:, :n] @ self.grav.T
        self.rel[:, :, i] = m.relative_velocity(x)
        self.piston[:, :, i] = xdot[:, 2 * n:]
        self.force[:, :, i] = m.damper_force(x)
        self.ws[:, :, i] = x[:, self._ws_idx]
        self.ws[:, :4, i] -= self.inputs["y_track"][:, :, k]
        self.i += 1

    def result(self):
        acc = {nm: self.acc[:, i, :self.i] for i, nm in enumerate(self.names)}
        st = {}
        for j, nm in enumerate(self.model.maxwell_names):
            short = nm.replace("bogie_", "")
            st[f"{short}_velocity_mps"] = self.rel[:, j, :self.i]
            st[f"{short}_piston_velocity_mps"] = self.piston[:, j, :self.i]
            st[f"{short}_force_n"] = self.force[:, j, :self.i]
        for j, nm in enumerate(self._ws_names):
            st[nm] = self.ws[:, j, :self.i]
        return acc, st
