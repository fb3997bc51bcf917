"""Fitting a model structure to the recording's features, with uncertainty, information criterion and held-out score.

The objective is the residual map's z-scores (notes §10.2: log band-level
residuals over their estimation noise plus the model-form floor) on the cells
the baseline can evaluate, plus Gaussian priors: re-tuned parameters at the
file's value with the file's relative uncertainty (``(ln theta - ln
theta_file) / u``), the track level and slope weakly at the assumed spectrum.
Bounded Levenberg-Marquardt (``scipy.optimize.least_squares``, trust-region
reflective) on log-transformed positive parameters.

* **Uncertainty**: ``cov = (J^T J)^-1 s^2`` at the optimum with
  ``s^2 = max(1, chi^2 / (n - k))`` (the usual inflation when the model does
  not reach the noise level), reported as one standard deviation.
* **Information criterion**: ``BIC = chi^2 + k ln n`` (Schwarz 1978, Ann.
  Stat. 6:461) with ``k`` the fitted parameters and ``n`` the cells.
* **Held-out prediction**: two folds over speed bins (even/odd); each fold is
  refitted on the other's cells (a few iterations from the full fit) and its
  chi^2 per cell on the held-out cells is the score (lower is better).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import least_squares

from carsway.diagnose.config import DiagnoseConfig
from carsway.diagnose.features import FeatureSet
from carsway.diagnose.predict import (
    PRIOR_LOG_LEVEL,
    PRIOR_SLOPE,
    Structure,
    noise_vector,
    parameter_specs,
    start_theta,
)
from carsway.diagnose.residuals import ResidualMap, residual_map

#: z assigned to each evaluable cell of a speed bin where the candidate model loses stability
#: (it predicts a limit cycle where the baseline's cells could be compared).
UNSTABLE_Z = 6.0


@dataclass(frozen=True, eq=False)
class FitResult:
    """A fitted structure (see the module docstring)."""

    structure: Structure
    theta: dict
    sd: dict
    chi2: float
    n_cells: int
    n_params: int
    bic: float
    cv: float
    lsd_db: float
    residuals: ResidualMap
    model: FeatureSet
    stable: np.ndarray
    converged: bool
    message: str
    backend: str
    n_evals: int = 0
    free: tuple = ()
    extra: dict = field(default_factory=dict)
    misfit_db: float = float("nan")

    @property
    def key(self) -> str:
        return self.structure.key

    def summary(self) -> dict:
        return {"structure": self.key, "chi2": self.chi2, "n_cells": self.n_cells, "n_params": self.n_params,
                "bic": self.bic, "cv_chi2_per_cell": self.cv, "lsd_db": self.lsd_db, "misfit_db": self.misfit_db,
                "converged": self.converged,
                "backend": self.backend, "theta": self.theta, "sd": self.sd, "message": self.message}


def model_parameters(structure: Structure, params, channels) -> int:
    """BIC's ``k`` of a structure: every parameter estimated from the recording, whichever stage fitted it.

    The nuisance (track level and slope, a noise floor per channel) and the re-tuned file parameters are
    fitted first and kept by the later fits; counting only what a later fit moves would penalise a
    candidate less than the baseline whose nuisance it inherits (it did, by ``3 ln n`` = 17 on the twin
    suite's 336 cells, and the suite's null-1000 got its "bump stop" mostly from that).  Schwarz (1978,
    Ann. Stat. 6:461): ``k`` is the dimension of the model.
    """
    return len(parameter_specs(structure, params, channels))


def recounted(fr: "FitResult", params, channels) -> "FitResult":
    """``fr`` with ``n_params`` and ``bic`` by :func:`model_parameters` (for diagnoses stored before it)."""
    k = model_parameters(fr.structure, params, channels)
    if k == fr.n_params:
        return fr
    return replace(fr, n_params=k, bic=fr.chi2 + k * np.log(max(fr.n_cells, 2)))


class Objective:
    """z-score residual vector of a structure on a fixed set of cells."""

    def __init__(self, predictor, rec: FeatureSet, structure: Structure, config: DiagnoseConfig, theta0: dict,
                 free, mask, track_range=(2.0, 200.0)):
        self.pred, self.rec, self.structure, self.config = predictor, rec, structure, config
        self.theta0 = dict(theta0)
        specs = {s.name: s for s in parameter_specs(structure, predictor.params, rec.channels)}
        self.specs = [specs[n] for n in free]
        self.free = tuple(free)
        self.mask = mask
        self.track_range = track_range
        self.last = None

    def theta(self, u) -> dict:
        th = dict(self.theta0)
        for s, x in zip(self.specs, u):
            th[s.name] = s.from_internal(x)
        return th

    def u0(self) -> np.ndarray:
        return np.array([s.to_internal(s.clip(self.theta0[s.name])) for s in self.specs])

    def bounds(self):
        b = np.array([s.bounds_internal() for s in self.specs]).reshape(-1, 2)
        return b[:, 0], b[:, 1]

    def evaluate(self, th: dict):
        model, stable = self.pred.features(self.structure, th)
        rm = residual_map(self.rec, model, self.config.floor_db, self.config.significance, self.track_range,
                          stable=stable, noise_psd=noise_vector(th, self.rec.channels))
        return model, stable, rm

    def cell_z(self, rm: ResidualMap, mask) -> np.ndarray:
        z = np.where(rm.valid, rm.z, UNSTABLE_Z)
        return z[mask]

    def priors(self, th: dict) -> np.ndarray:
        out = [np.log(th["track.level"]) / PRIOR_LOG_LEVEL, th["track.slope"] / PRIOR_SLOPE]
        params = self.pred.params
        for k, v in th.items():
            if k.startswith("retune."):
                d = k[len("retune."):]
                out.append(np.log(v / params.get(d)) / params.uncertainty(d))
        return np.array(out)

    def __call__(self, u, mask=None):
        th = self.theta(u)
        model, stable, rm = self.evaluate(th)
        self.last = (th, model, stable, rm)
        return np.concatenate([self.cell_z(rm, self.mask if mask is None else mask), self.priors(th)])


def _sd(obj: Objective, jac, chi2: float, n: int, theta: dict) -> dict:
    k = len(obj.specs)
    out = {}
    if k == 0 or jac is None:
        return out
    jtj = jac.T @ jac
    s2 = max(1.0, chi2 / max(1, n - k))
    try:
        cov = np.linalg.pinv(jtj) * s2
    except np.linalg.LinAlgError:
        return {s.name: float("nan") for s in obj.specs}
    for i, s in enumerate(obj.specs):
        sdu = float(np.sqrt(max(cov[i, i], 0.0)))
        out[s.name] = theta[s.name] * sdu if s.log else sdu
    return out


def fit(predictor, rec: FeatureSet, structure: Structure, config: DiagnoseConfig, mask, theta0: dict | None = None,
        free=None, max_nfev: int = 10, cv: bool = True, track_range=(2.0, 200.0), robust: bool = False) -> FitResult:
    """Fit ``structure`` on the cells ``mask`` (see the module docstring).

    Parameters
    ----------
    predictor : SpectralPredictor or SimulationPredictor
    rec : FeatureSet
        The recording's features.
    structure : Structure
    config : DiagnoseConfig
    mask : ndarray of bool (n_bins, n_channels, n_bands)
        Cells of the objective (fixed during the fit).
    theta0 : dict, optional
        Start values (default :func:`start_theta`).
    free : sequence of str, optional
        Parameters to fit (default: all of the structure's except the noise floors).
    max_nfev : int
        Largest number of trust-region steps; each costs one model evaluation plus one per free
        parameter for the finite-difference Jacobian (scipy does not count those).
    robust : bool
        Soft-L1 loss (``2 (sqrt(1 + z^2) - 1)``, quadratic for ``|z| < 1``, linear beyond): the
        nuisance parameters are then set by the cells that agree, not dragged by a mismatch.
    """
    params = predictor.params
    th0 = start_theta(structure, params, rec.channels, theta0)
    if free is None:
        free = [s.name for s in parameter_specs(structure, params, rec.channels) if not s.name.startswith("noise.")]
    obj = Objective(predictor, rec, structure, config, th0, free, mask, track_range)
    n0 = predictor.n_evals
    if len(obj.specs):
        lo, hi = obj.bounds()
        u0 = np.clip(obj.u0(), lo + 1e-9, hi - 1e-9)
        res = least_squares(obj, u0, bounds=(lo, hi), method="trf", diff_step=0.02, max_nfev=max_nfev,
                            x_scale="jac", xtol=1e-4, ftol=1e-5, loss="soft_l1" if robust else "linear")
        u, jac, ok, msg = res.x, res.jac, bool(res.success), str(res.message)
        obj(u)
    else:
        u, jac, ok, msg = np.zeros(0), None, True, "nothing to fit"
        obj(u)
    th, model, stable, rm = obj.last
    z = obj.cell_z(rm, mask)
    chi2 = float(np.sum(z**2))
    n = int(mask.sum())
    sd = _sd(obj, None if jac is None else jac[:n], chi2, n, th)
    cvs = _cross_validate(obj, u, mask, rec) if (cv and len(obj.specs)) else float("nan")
    k = model_parameters(structure, params, rec.channels)
    lsd = float(np.sqrt(np.mean(np.where(rm.valid, rm.r_db, 0.0)[mask] ** 2))) if n else float("nan")
    return FitResult(structure, th, sd, chi2, n, k, chi2 + k * np.log(max(n, 2)), cvs, lsd, rm, model, stable,
                     ok, msg, getattr(predictor, "backend", "?"), predictor.n_evals - n0, tuple(free),
                     misfit_db=rm.misfit_db(mask))


def _cross_validate(obj: Objective, u_full, mask, rec: FeatureSet) -> float:
    """Two-fold held-out chi^2 per cell over speed bins (even / odd of the bins with cells)."""
    bins_with = np.flatnonzero(mask.any(axis=(1, 2)))
    if len(bins_with) < 2:
        return float("nan")
    folds = [bins_with[0::2], bins_with[1::2]]
    tot, cnt = 0.0, 0
    lo, hi = obj.bounds()
    for test in folds:
        test_mask = np.zeros_like(mask)
        test_mask[test] = mask[test]
        train_mask = mask & ~test_mask
        if not train_mask.any() or not test_mask.any():
            continue
        res = least_squares(lambda x: obj(x, train_mask), np.clip(u_full, lo + 1e-9, hi - 1e-9), bounds=(lo, hi),
                            method="trf", diff_step=0.02, max_nfev=3, x_scale="jac")
        obj(res.x)
        z = obj.cell_z(obj.last[3], test_mask)
        tot += float(np.sum(z**2))
        cnt += int(test_mask.sum())
    return tot / cnt if cnt else float("nan")


def evaluate(predictor, rec: FeatureSet, structure: Structure, config: DiagnoseConfig, theta: dict, mask,
             track_range=(2.0, 200.0)) -> FitResult:
    """The same statistics for given parameters (no fitting)."""
    th = start_theta(structure, predictor.params, rec.channels, theta)
    obj = Objective(predictor, rec, structure, config, th, (), mask, track_range)
    obj(np.zeros(0))
    th, model, stable, rm = obj.last
    z = obj.cell_z(rm, mask)
    chi2 = float(np.sum(z**2))
    n = int(mask.sum())
    lsd = float(np.sqrt(np.mean(np.where(rm.valid, rm.r_db, 0.0)[mask] ** 2))) if n else float("nan")
    return FitResult(structure, th, {}, chi2, n, 0, chi2, float("nan"), lsd, rm, model, stable, True,
                     "evaluated", getattr(predictor, "backend", "?"), misfit_db=rm.misfit_db(mask))
