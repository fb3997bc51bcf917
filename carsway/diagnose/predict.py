"""Model predictions of the recording's features: a model structure, its parameters, two back-ends.

A **structure** is the baseline vehicle plus zero or more catalogue
mechanisms plus a list of file parameters free to re-tune.  Its parameter
vector ``theta`` is a flat dict with namespaced keys:

* ``track.level``, ``track.slope`` - the track spectrum's level and slope
  (nuisance parameters of every structure; the track is an input);
* ``noise.<channel>`` - white measurement-noise floor [(m/s^2)^2/Hz];
* ``retune.<section.key>`` - a file parameter within its stated uncertainty;
* ``<mechanism key>.<parameter>`` - a mechanism's parameters.

:class:`SpectralPredictor` evaluates one ``theta`` with the statistically
linearised spectral model (:mod:`carsway.diagnose.stochastic`);
:class:`carsway.diagnose.simbackend.SimulationPredictor` evaluates a batch
with the nonlinear time simulation.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from carsway.diagnose.catalogue.base import Mechanism, ParamSpec
from carsway.diagnose.config import DiagnoseConfig
from carsway.diagnose.features import FeatureSet, model_features
from carsway.diagnose.sensors import SensorLayout
from carsway.diagnose.stochastic import ModelSpec, TrackInput, baseline_spec, respond
from carsway.model.params import VehicleParams, param_range

#: Bounds of the nuisance parameters.
TRACK_LEVEL = ParamSpec("track.level", "1", 0.02, 50.0, 1.0, True, "track PSD level factor")
TRACK_SLOPE = ParamSpec("track.slope", "1", -1.5, 1.5, 0.0, False, "track PSD slope exponent")
NOISE = ParamSpec("noise", "(m/s^2)^2/Hz", 1e-10, 1e-2, 1e-7, True, "measurement-noise floor")
#: Prior widths of the nuisance parameters (weak: keep them from wandering where the data are silent).
PRIOR_LOG_LEVEL = np.log(10.0)
PRIOR_SLOPE = 1.0
#: Re-tuning bounds: the stated relative uncertainty times this factor (2 = two standard deviations).
RETUNE_BOUND_FACTOR = 2.0


@dataclass(frozen=True)
class Structure:
    """Baseline + mechanisms + re-tuned parameters (see the module docstring)."""

    mechanisms: tuple = ()
    retune: tuple = ()

    @property
    def key(self) -> str:
        return "+".join(m.key for m in self.mechanisms) or "baseline"

    def with_retune(self, names) -> "Structure":
        return replace(self, retune=tuple(names))


def retune_spec(params: VehicleParams, dotted: str) -> ParamSpec | None:
    """Bounds of a re-tuned parameter: the file value times ``1 +- 2 u`` inside its plausible range."""
    u = params.uncertainty(dotted)
    v = params.get(dotted)
    if u is None or u <= 0 or not isinstance(v, float) or v <= 0:
        return None
    lo_p, hi_p = param_range(dotted)
    f = 1.0 + RETUNE_BOUND_FACTOR * u
    lo, hi = v / f, v * f
    if lo_p is not None:
        lo = max(lo, lo_p)
    if hi_p is not None:
        hi = min(hi, hi_p)
    if not hi > lo:
        return None
    return ParamSpec(f"retune.{dotted}", "", lo, hi, v, True, dotted)


def parameter_specs(structure: Structure, params: VehicleParams, channels, noise: bool = True) -> list[ParamSpec]:
    """All parameters of a structure (nuisance first)."""
    out = [TRACK_LEVEL, TRACK_SLOPE]
    if noise:
        out += [replace(NOISE, name=f"noise.{c}") for c in channels]
    for d in structure.retune:
        s = retune_spec(params, d)
        if s is not None:
            out.append(s)
    for m in structure.mechanisms:
        out += [replace(p, name=f"{m.key}.{p.name}") for p in m.parameters]
    return out


def start_theta(structure: Structure, params: VehicleParams, channels, prior: dict | None = None) -> dict:
    """Start values: nuisance and re-tuned values from ``prior`` (an earlier fit) else defaults."""
    prior = prior or {}
    th = {"track.level": prior.get("track.level", 1.0), "track.slope": prior.get("track.slope", 0.0)}
    for c in channels:
        th[f"noise.{c}"] = prior.get(f"noise.{c}", NOISE.start)
    for d in structure.retune:
        if retune_spec(params, d) is not None:
            th[f"retune.{d}"] = prior.get(f"retune.{d}", params.get(d))
    for m in structure.mechanisms:
        st = m.start(params)
        for p in m.parameters:
            th[f"{m.key}.{p.name}"] = prior.get(f"{m.key}.{p.name}", st[p.name])
    return th


def mechanism_theta(theta: dict, m: Mechanism) -> dict:
    pre = f"{m.key}."
    return {k[len(pre):]: v for k, v in theta.items() if k.startswith(pre)}


def retuned_params(params: VehicleParams, theta: dict) -> VehicleParams:
    ch = {k[len("retune."):]: float(v) for k, v in theta.items() if k.startswith("retune.")}
    if not ch:
        return params
    return params.replace(_note="carsway diagnose: re-tuned within the stated uncertainty", **ch)


def noise_vector(theta: dict, channels) -> np.ndarray:
    return np.array([float(theta.get(f"noise.{c}", 0.0)) for c in channels])


def track_input(config: DiagnoseConfig, theta: dict) -> TrackInput:
    return TrackInput(config.track_spectrum, level=float(theta.get("track.level", 1.0)),
                      slope=float(theta.get("track.slope", 0.0)))


class SpectralPredictor:
    """Features of a structure at ``theta`` from the spectral model, at the recording's bin speeds."""

    backend = "spectral"

    def __init__(self, params: VehicleParams, layout: SensorLayout, rec: FeatureSet, config: DiagnoseConfig):
        self.params = params
        self.layout = layout
        self.rec = rec
        self.config = config
        self.speeds = rec.speeds_mps
        self._ref_state = None
        self.n_evals = 0

    def spec(self, structure: Structure, theta: dict) -> ModelSpec:
        p = retuned_params(self.params, theta)
        spec = baseline_spec(p, self.layout, track_input(self.config, theta))
        if self.config.sensor_gravity:
            spec = spec.with_changes(sensors=tuple(replace(s, gravity_gain=1.0) for s in spec.sensors))
        for m in structure.mechanisms:
            spec = m.spectral(spec, mechanism_theta(theta, m))
        return spec

    def response(self, structure: Structure, theta: dict):
        spec = self.spec(structure, theta)
        resp, state = respond(spec, self.speeds, pairs=self.rec.pairs, warm=self._ref_state, return_state=True)
        if self._ref_state is None and resp.stable.all() and resp.converged.all():
            # one fixed reference state (the first, the baseline's): every later evaluation starts from it,
            # so that the result is a function of theta alone (the equivalent-linear fixed point can be
            # path dependent); an evaluation that does not converge from it falls back to the continuation
            self._ref_state = state
        self.n_evals += 1
        return resp

    def features(self, structure: Structure, theta: dict) -> tuple[FeatureSet, np.ndarray]:
        resp = self.response(structure, theta)
        return model_features(resp, self.rec, self.config), resp.stable


class CorrectedPredictor:
    """The spectral model corrected cell by cell to the time simulation of a reference structure.

    ``level(theta) = level_spectral(theta) * level_sim(ref) / level_spectral(ref)``
    (a multi-fidelity "delta" correction: the fast model supplies the change
    caused by parameters and mechanisms, the time simulation the absolute level
    the statistical linearisation gets wrong near limit cycles and with steep
    contact laws, notes §10.8).  The reference simulation's estimation noise
    enters every comparison through ``band_nu``.
    """

    backend = "spectral (corrected to simulation)"

    def __init__(self, spectral: SpectralPredictor, ref_spec_features: FeatureSet, ref_sim_features: FeatureSet):
        self.inner = spectral
        self.params = spectral.params
        self.config = spectral.config
        self.rec = spectral.rec
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = ref_sim_features.band_level / ref_spec_features.band_level
        self.ratio = np.where(np.isfinite(ratio) & (ratio > 0), ratio, np.nan)
        self.nu = ref_sim_features.band_nu
        self.sim = ref_sim_features

    @property
    def n_evals(self):
        return self.inner.n_evals

    def features(self, structure: Structure, theta: dict):
        fs, stable = self.inner.features(structure, theta)
        lev = fs.band_level * self.ratio
        cls = fs.class_level * self.ratio[:, None]
        return replace(fs, band_level=lev, band_nu=self.nu, class_level=cls,
                       source="spectral model corrected to the simulation"), stable
