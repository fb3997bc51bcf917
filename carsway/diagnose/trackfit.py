"""The track's level and slope profiled out of a simulated comparison.

The track irregularity is an input of the comparison, not vehicle physics, and
its level and slope are known only as well as the recording tells them.  The
spectral model fits them (:mod:`carsway.diagnose.fit`), but a simulated model
runs at the spectral estimate, and near the stability limit the two models
differ: a baseline simulated on the spectral track level then misfits the
recording, and a mechanism that scales the response (a conicity a little off)
is fitted to stand in for the track (the twin suite's nulls named "conicity",
docs/diagnose.md).  So every simulated comparison gets the track level and
slope that fit it best, the same way for the baseline and for each candidate.

The model's track PSD is ``level * S(k) * (k * 30 m)^slope``
(:class:`carsway.diagnose.stochastic.TrackInput`).  For a response that is
linear in the track input, ``S_y(f) = |H(f)|^2 S_x(k = f / V) / V`` at speed
``V`` (Newland, *An Introduction to Random Vibrations*, 3rd ed., 1993, §7.3;
notes §10.1), so a level factor ``a`` and a slope change ``b`` scale the
simulated band level of band ``f`` in speed bin ``V`` by ``a (30 f / V)^b``
exactly.  For the nonlinear model it is the first-order change (the
amplitude-dependent parts do not move with it); the correction is bounded
(``MAX_LEVEL_FACTOR``, ``MAX_SLOPE_CHANGE``) to stay where that holds.

``a`` and ``b`` minimise the chi^2 of the band levels (the residual map's
``z = r / sigma``, :mod:`carsway.diagnose.residuals`) by Gauss-Newton in
``(ln a, b)``; the measurement-noise floor is added after the scaling.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from carsway.diagnose.predict import TRACK_LEVEL, TRACK_SLOPE, noise_vector
from carsway.diagnose.residuals import DB, band_variance_db2
from carsway.diagnose.stochastic import TrackInput

#: The model's reference wavelength of the slope (the same number the simulated track was made with).
REF_WAVELENGTH_M = TrackInput.ref_wavelength_m
#: The profiled level stays within this factor of the simulated one, the slope within this change.
MAX_LEVEL_FACTOR = 3.0
MAX_SLOPE_CHANGE = 0.5
ITERATIONS = 8


def _log_k(rec, centres_hz: np.ndarray) -> np.ndarray:
    """``ln(30 m * f / V)`` per speed bin and band."""
    v = np.maximum(rec.speeds_mps, 1e-3)
    return np.log(REF_WAVELENGTH_M * centres_hz[None, :] / v[:, None])


def profile_track(rec, feats, theta: dict, config, mask) -> tuple:
    """``(feats, theta)`` with the track level and slope that fit ``rec`` best on ``mask``.

    Parameters
    ----------
    rec, feats : FeatureSet
        The recording's features and a simulated model's (same bins, channels, bands).
    theta : dict
        The model's values; ``track.level`` and ``track.slope`` are the ones it was simulated with.
    config : DiagnoseConfig
    mask : ndarray of bool (n_bins, n_channels, n_bands)
        Cells that enter the comparison.

    Returns
    -------
    (FeatureSet, dict)
        The features scaled by ``a (30 f / V)^b`` (band levels, amplitude classes, PSD) and ``theta``
        with ``track.level * a`` and ``track.slope + b``; unchanged if no cell can be used.
    """
    lev_m, lev_s = rec.band_level, feats.band_level
    noise = noise_vector(theta, rec.channels)[None, :, None]
    use = np.asarray(mask, bool) & np.isfinite(lev_m) & np.isfinite(lev_s) & (lev_m > 0) & (lev_s > 0)
    if use.sum() < 3:
        return feats, theta
    level0 = float(theta.get("track.level", 1.0))
    slope0 = float(theta.get("track.slope", 0.0))
    lk = np.broadcast_to(_log_k(rec, rec.band_centres_hz)[:, None, :], lev_m.shape)[use]
    sig = np.sqrt(band_variance_db2(rec.band_nu, feats.band_nu, config.floor_db))[use]
    ym, ys, yn = lev_m[use], lev_s[use], np.broadcast_to(noise, lev_m.shape)[use]
    # bounds: the nuisance's own range, and the first-order neighbourhood of the simulated values
    lo = np.array([max(np.log(TRACK_LEVEL.lo / level0), -np.log(MAX_LEVEL_FACTOR)),
                   max(TRACK_SLOPE.lo - slope0, -MAX_SLOPE_CHANGE)])
    hi = np.array([min(np.log(TRACK_LEVEL.hi / level0), np.log(MAX_LEVEL_FACTOR)),
                   min(TRACK_SLOPE.hi - slope0, MAX_SLOPE_CHANGE)])

    def resid(x):
        g = np.exp(x[0] + x[1] * lk)
        model = g * ys + yn
        z = 10.0 * np.log10(ym / model) / sig
        share = g * ys / model
        return z, share

    x = np.zeros(2)
    z, share = resid(x)
    cost = float(z @ z)
    for _ in range(ITERATIONS):
        jac = -(DB * share / sig)[:, None] * np.column_stack([np.ones_like(lk), lk])
        try:
            step = np.linalg.lstsq(jac, -z, rcond=None)[0]
        except np.linalg.LinAlgError:
            break
        for _half in range(6):
            xn = np.clip(x + step, lo, hi)
            zn, sn = resid(xn)
            cn = float(zn @ zn)
            if cn < cost:
                break
            step = step / 2.0
        else:
            break
        done = cost - cn < 1e-6 * max(cost, 1.0)
        x, z, share, cost = xn, zn, sn, cn
        if done:
            break
    if not np.any(x):
        return feats, theta
    gain = np.exp(x[0] + x[1] * _log_k(rec, feats.band_centres_hz))[:, None, :]
    gain_f = np.exp(x[0] + x[1] * _log_k(rec, np.maximum(np.asarray(feats.freq_hz, float), 1e-6)))[:, None, :]
    psd = feats.psd * gain_f if np.shape(feats.psd)[-1:] == np.shape(gain_f)[-1:] else feats.psd
    out = replace(feats, band_level=feats.band_level * gain, class_level=feats.class_level * gain[:, None],
                  psd=psd)
    th = dict(theta)
    th["track.level"] = level0 * float(np.exp(x[0]))
    th["track.slope"] = slope0 + float(x[1])
    return out, th
