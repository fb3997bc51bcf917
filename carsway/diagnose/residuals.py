"""The residual map: where recording and model differ, cell by cell, and whether it is more than noise.

For channel ``c``, speed bin ``V`` and band ``b`` (notes §10.2)::

    r = 10 log10(S_meas / S_model)                [dB]
    sigma^2 = (10 / ln 10)^2 (1/nu_meas + 1/nu_model) + floor^2
    z = r / sigma

``nu`` is the effective number of independent averages of a band level
(:func:`carsway.diagnose.features.band_levels`; ``var ln S = 1/nu``, the
chi^2 result of notes §10.2, so ``sigma = 4.34 / sqrt(nu)`` dB), infinite for
an exact spectral model.  ``floor`` is the model-form tolerance.

A cell is evaluated only where both spectra exist, the bin has enough data,
the model is stable there, and the band lies inside the wavelength range of
the track spectrum at that speed (``V / lambda_max <= f <= V / lambda_min``);
elsewhere the model has no excitation to compare.

Noise is never reported as a finding.  A cell is significant when

* it alone exceeds the Bonferroni threshold of the map (``|z| > Phi^-1(1 - 0.025 / n_cells)``), or
* it belongs to a connected region (same channel; neighbouring bands or speed bins; same sign) of at
  least two cells with ``|z| > 3.0`` or at least three with ``|z| > 2.5``.

Under the null hypothesis with independent standard normal z the expected number of false regions of
a map of ``n`` cells would be about ``2 n P(z > 3)^2 x 2`` for pairs and ``6 n P(z > 2.5)^3 x 2`` for
triples (each cell has about two neighbours forward, a triple about six shapes; both signs): 0.002 and
0.001 for the ~300 cells of a field test.  The z of neighbouring cells are not independent (adjacent
bands share spectral leakage, a model-form error is smooth in frequency and speed), and the margin is
there for that: with the earlier rules (pairs above 2.5, triples above 2.0; 0.04 + 0.04 by the same
count) the twin suite's simulated null maps had 6 and 9 false findings at a chi^2 per degree of
freedom of 1.0 (2026-12-13: null-1000, null-1014), and with these none.  The map-wide chi^2 test
says whether the baseline fits within noise at all.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats

from carsway.diagnose.features import FeatureSet

DB = 10.0 / np.log(10.0)


@dataclass(frozen=True, eq=False)
class ResidualMap:
    """Residuals of a recording against a model over channel x speed bin x band (x amplitude class).

    Attributes
    ----------
    r_db, sigma_db, z : ndarray (n_bins, n_channels, n_bands)
    valid : ndarray of bool, same shape
    invalid_reason : ndarray of str, same shape ("" where valid)
    class_r_db, class_sigma_db : ndarray (n_bins, n_classes, n_channels, n_bands)
    single_threshold : float
        |z| above which one cell alone is significant (Bonferroni over the map).
    significant : ndarray of bool
        Cells that are findings (single or in a cluster).
    """

    channels: tuple
    bins: tuple
    band_edges_hz: np.ndarray
    r_db: np.ndarray
    sigma_db: np.ndarray
    z: np.ndarray
    valid: np.ndarray
    invalid_reason: np.ndarray
    class_r_db: np.ndarray
    class_sigma_db: np.ndarray
    single_threshold: float
    cluster_threshold: float
    significant: np.ndarray
    noise_db: np.ndarray = None     # estimation-noise standard deviation per cell (no model-form floor)

    # --- summaries ---------------------------------------------------------------
    @property
    def n_valid(self) -> int:
        return int(self.valid.sum())

    @property
    def band_centres_hz(self) -> np.ndarray:
        e = self.band_edges_hz
        return np.sqrt(e[:-1] * e[1:])

    def chi2(self) -> float:
        return float(np.sum(self.z[self.valid] ** 2))

    def p_value(self, n_params: int = 0) -> float:
        """P(chi^2 >= observed) for the map's cells (the "nothing is missing" test)."""
        dof = max(1, self.n_valid - n_params)
        return float(stats.chi2.sf(self.chi2(), dof))

    def lsd_db(self, mask=None) -> float:
        """Log-spectral distance sqrt(mean r^2) [dB] over the valid cells (notes §10.2): the misfit."""
        m = self.valid if mask is None else (self.valid & mask)
        if not m.any():
            return float("nan")
        return float(np.sqrt(np.mean(self.r_db[m] ** 2)))

    def misfit_db(self, mask=None) -> float:
        """Misfit beyond the estimation noise: ``sqrt(max(0, mean(r^2 - sigma_noise^2)))`` [dB].

        The log-spectral distance of two spectra that differ only by estimation
        noise is not zero (about 1 dB for the averages of a field test); this
        removes the expected noise part, so that the misfit of a correct model
        is near zero and the ratio before/after measures the improvement.
        """
        m = self.valid if mask is None else (self.valid & mask)
        if not m.any() or self.noise_db is None:
            return float("nan")
        return float(np.sqrt(max(0.0, np.mean(self.r_db[m] ** 2 - self.noise_db[m] ** 2))))

    def lsd_by(self, axis: str) -> np.ndarray:
        """LSD per channel or per speed bin."""
        out = []
        n = len(self.channels) if axis == "channel" else len(self.bins)
        for i in range(n):
            m = np.zeros_like(self.valid)
            if axis == "channel":
                m[:, i] = True
            else:
                m[i] = True
            out.append(self.lsd_db(m))
        return np.array(out)

    def expected_false_cells(self) -> float:
        """Cells expected above the single-cell threshold by chance."""
        return float(self.n_valid * 2 * stats.norm.sf(self.single_threshold))

    def fits_within_noise(self, alpha: float = 0.01, n_params: int = 0) -> bool:
        """True if no cell is a finding and the chi^2 test does not reject at ``alpha``."""
        return (not self.significant.any()) and self.p_value(n_params) > alpha

    def to_pandas(self) -> pd.DataFrame:
        rows = []
        e = self.band_edges_hz
        for i, b in enumerate(self.bins):
            for j, ch in enumerate(self.channels):
                for k in range(len(e) - 1):
                    rows.append({"speed_bin": b.label, "speed_kmh": b.speed_mps * 3.6, "channel": ch,
                                 "band_lo_hz": e[k], "band_hi_hz": e[k + 1], "r_db": self.r_db[i, j, k],
                                 "sigma_db": self.sigma_db[i, j, k], "z": self.z[i, j, k],
                                 "valid": bool(self.valid[i, j, k]), "significant": bool(self.significant[i, j, k]),
                                 "not_evaluated": self.invalid_reason[i, j, k]})
        return pd.DataFrame(rows)


#: Cluster rules: (|z| threshold, least number of connected cells).
CLUSTER_RULES = ((3.0, 2), (2.5, 3))


def _in_clusters(mask: np.ndarray, min_size: int) -> np.ndarray:
    """Cells of ``mask`` in connected regions (per channel, 4-connected over bins x bands) of ``min_size`` or more."""
    from scipy import ndimage

    out = np.zeros_like(mask)
    for j in range(mask.shape[1]):
        lab, n = ndimage.label(mask[:, j, :])
        if n == 0:
            continue
        sizes = np.bincount(lab.ravel())
        keep = np.flatnonzero(sizes >= min_size)
        keep = keep[keep > 0]
        out[:, j, :] = np.isin(lab, keep)
    return out


def residual_map(meas: FeatureSet, model: FeatureSet, floor_db: float = 1.0, significance: float = 3.0,
                 wavelength_range_m=(2.0, 200.0), stable=None, noise_psd=None) -> ResidualMap:
    """Residual map of ``meas`` against ``model`` (same channels, bins and bands).

    Parameters
    ----------
    meas, model : FeatureSet
    floor_db : float
        Model-form tolerance [dB] (added in quadrature).
    significance : float
        Lowest single-cell threshold (the Bonferroni threshold is used when higher).
    wavelength_range_m : (float, float)
        Wavelengths the model's track spectrum covers [m].
    stable : array of bool (n_bins,), optional
        Bins where the model applies (e.g. the spectral model is stable).
    noise_psd : array (n_channels,), optional
        Measurement-noise floor added to the model [(m/s^2)^2/Hz].
    """
    lev_m = meas.band_level
    lev_s = model.band_level.copy()
    if noise_psd is not None:
        lev_s = lev_s + np.asarray(noise_psd)[None, :, None]
    nb, nc, nd = lev_m.shape
    reason = np.full((nb, nc, nd), "", dtype=object)
    ok_bin = meas.ok_bins()
    reason[~ok_bin] = "too little data in this speed bin"
    if stable is not None:
        st = np.asarray(stable, bool)
        reason[(reason == "") & ~st[:, None, None]] = "model not stationary here (limit cycle)"
    e = meas.band_edges_hz
    v = meas.speeds_mps
    lam_min, lam_max = wavelength_range_m
    outside = (e[None, :-1] < v[:, None] / lam_max) | (e[None, 1:] > v[:, None] / lam_min)
    reason[(reason == "") & outside[:, None, :]] = "outside the track spectrum's wavelength range"
    bad = ~(np.isfinite(lev_m) & np.isfinite(lev_s) & (lev_m > 0) & (lev_s > 0))
    reason[(reason == "") & bad] = "no spectrum"
    valid = reason == ""
    with np.errstate(divide="ignore", invalid="ignore"):
        r = 10.0 * np.log10(lev_m / lev_s)
        var = band_variance_db2(meas.band_nu, model.band_nu, floor_db)
    sigma = np.sqrt(var)
    noise = np.sqrt(np.maximum(var - floor_db**2, 0.0))
    z = np.where(valid, r / sigma, 0.0)
    r = np.where(valid, r, np.nan)
    n = max(1, int(valid.sum()))
    single = max(significance, float(stats.norm.isf(0.025 / n)))
    significant = valid & (np.abs(z) > single)
    for thr, size in CLUSTER_RULES:
        significant |= _in_clusters(valid & (z > thr), size) | _in_clusters(valid & (z < -thr), size)
    # amplitude classes against the bin's model level
    lev_c = meas.class_level
    lev_sc = lev_s[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        cr = 10.0 * np.log10(lev_c / lev_sc)
        cs = np.sqrt(DB**2 * (_inv(meas.class_nu) + _inv(model.band_nu)[:, None]) + floor_db**2)
    cr = np.where(valid[:, None], cr, np.nan)
    return ResidualMap(meas.channels, meas.bins, e, r, sigma, z, valid, reason, cr, cs, single,
                       significance, significant, noise)


def amplitude_contrast(meas: FeatureSet, model: FeatureSet, valid: np.ndarray, floor_db: float = 0.0):
    """z of the amplitude contrast: (highest - lowest amplitude class) of the recording against the model's.

    Within a speed bin the windows are split into amplitude classes by the swaying-band rms of the
    reference channel (:func:`carsway.diagnose.features.features_from_windows`), for the recording and
    for a simulated model alike.  ``d = [r_hi - r_lo]_meas - [r_hi - r_lo]_model`` in dB compares how
    the spectrum changes with amplitude - the mark of a nonlinearity (notes §10.3 "segment amplitude",
    §10.7) that the bin means average away.  A linear model has no contrast; a model without classes
    (the spectral model) returns NaN.  ``sigma^2`` is the sum of the four class variances (4.34^2 / nu).
    """
    cm, cs = meas.class_level, model.class_level
    nm, ns = meas.class_nu, model.class_nu
    if cm.shape[1] < 2 or not np.isfinite(ns).all() and np.all(np.isinf(ns)):
        return np.full(valid.shape, np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = 10 * np.log10(cm[:, -1] / cm[:, 0]) - 10 * np.log10(cs[:, -1] / cs[:, 0])
        var = DB**2 * (_inv(nm[:, -1]) + _inv(nm[:, 0]) + _inv(ns[:, -1]) + _inv(ns[:, 0])) + floor_db**2
        z = d / np.sqrt(var)
    return np.where(valid & np.isfinite(z), z, np.nan)


def band_variance_db2(meas_nu, model_nu, floor_db: float) -> np.ndarray:
    """Variance [dB^2] of a band-level residual: ``(10 / ln 10)^2 (1/nu_meas + 1/nu_model) + floor^2``
    (module docstring; ``nu`` infinite for an exact model)."""
    return DB**2 * (_inv(meas_nu) + _inv(model_nu)) + floor_db**2


def _inv(nu):
    nu = np.asarray(nu, dtype=float)
    with np.errstate(divide="ignore"):
        return np.where(nu > 0, 1.0 / nu, np.inf)
