"""Re-tuning the vehicle file's own parameters within their stated uncertainty, before any new physics.

"First re-tune the existing parameters within their stated uncertainty; what
re-tuning cannot remove is evidence of missing physics" (issue 5 §3; notes
§10: the parameter-only test).  The file states a relative uncertainty ``u``
for most values (``VehicleParams.uncertainty``).  carsway

1. ranks the parameters by how much a change of ``u`` moves the features,
   measured in units of the estimation noise (``||dz||`` of the band-level
   z-scores, one spectral-model evaluation per parameter);
2. fits the most influential ones (at most ``max_params``) together with the
   track level and slope, each bounded to ``value (1 +- 2u)^+-1`` with a
   Gaussian prior of width ``u`` (:mod:`carsway.diagnose.fit`);
3. reports a parameter as **mis-set** when the fit moves it by more than one
   stated uncertainty and the move is significant (more than twice its
   fitted standard deviation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from carsway.diagnose._pool import fork_map
from carsway.diagnose.features import FeatureSet
from carsway.diagnose.predict import Structure, retune_spec

#: Parameters the lateral diagnosis model does not use (vertical suspension of the 42-DOF model,
#: the eigenvalue model's linearisation block) or that a re-tune must not touch.
EXCLUDED_SECTIONS = ("linear",)
EXCLUDED = {"primary.vertical_stiffness_npm", "primary.vertical_damping_nspm", "secondary.vertical_damping_nspm",
            "contact.vertical_stiffness_npm", "carbody.pitch_inertia_kgm2", "bogie.pitch_inertia_kgm2",
            "wheelset.spin_inertia_kgm2", "creep.polach_k_a", "creep.polach_k_s", "geometry.traction_rod_height_m",
            "secondary.traction_rod_stiffness_npm", "secondary.traction_rod_damping_nspm",
            "secondary.longitudinal_stiffness_npm"}


@dataclass(frozen=True)
class Sensitivity:
    """Influence of each uncertain parameter on the features, in noise units."""

    names: tuple
    influence: tuple      # ||dz|| for a change of one stated uncertainty

    def top(self, n: int, threshold: float = 1.0) -> list[str]:
        order = np.argsort(self.influence)[::-1]
        return [self.names[i] for i in order[:n] if self.influence[i] >= threshold]

    def to_dict(self) -> dict:
        return {n: float(v) for n, v in sorted(zip(self.names, self.influence), key=lambda t: -t[1])}


def candidates(params) -> list[str]:
    """Dotted names of the parameters that can be re-tuned (an uncertainty, a positive float value)."""
    out = []
    for dotted, value in params.items():
        section = dotted.split(".")[0]
        if section in EXCLUDED_SECTIONS or dotted in EXCLUDED:
            continue
        if retune_spec(params, dotted) is not None:
            out.append(dotted)
    return out


def sensitivity(predictor, rec: FeatureSet, mask, theta: dict, names=None, n_jobs: int = 1) -> Sensitivity:
    """||dz|| of every candidate for a relative change of its stated uncertainty (module docstring, step 1).

    The evaluations are independent: ``n_jobs`` forked processes share them (:func:`fork_map`).
    """
    from carsway.diagnose.fit import Objective

    params = predictor.params
    names = list(names) if names is not None else candidates(params)
    base = Structure()
    obj0 = Objective(predictor, rec, base, predictor.config, theta, (), mask)
    z0 = obj0(np.zeros(0))[: int(mask.sum())]

    def one(i):
        d = names[i]
        th = dict(theta)
        th[f"retune.{d}"] = params.get(d) * (1.0 + params.uncertainty(d))
        obj = Objective(predictor, rec, Structure(retune=(d,)), predictor.config, th, (), mask)
        z = obj(np.zeros(0))[: int(mask.sum())]
        return float(np.sqrt(np.sum((z - z0) ** 2)))

    return Sensitivity(tuple(names), tuple(fork_map(one, len(names), n_jobs)))


def n_uncertainties(file_value: float, value: float, uncertainty: float) -> float:
    """How many stated (relative) uncertainties ``value`` is from ``file_value``, on the log scale.

    ``|ln(value / file_value)| / ln(1 + u)``: a factor ``1 + u`` either way is one uncertainty, so that a
    parameter cut to a tenth is not "within 100 %".
    """
    return float(abs(np.log(value / file_value)) / np.log1p(uncertainty))


def mis_set(params, theta: dict, sd: dict) -> list[dict]:
    """Re-tuned parameters that moved by more than their stated uncertainty, significantly (step 3)."""
    out = []
    for k, v in theta.items():
        if not k.startswith("retune."):
            continue
        d = k[len("retune."):]
        v0 = params.get(d)
        u = params.uncertainty(d)
        rel = v / v0 - 1.0
        s = sd.get(k, float("nan"))
        significant = np.isfinite(s) and abs(v - v0) > 2.0 * s
        if n_uncertainties(v0, v, u) > 1.0 and significant:
            out.append({"parameter": d, "file_value": v0, "fitted_value": v, "sd": s, "change": rel,
                        "stated_uncertainty": u})
    return out
