"""Ride comfort per EN 12299 and ISO 2631-1/-4: frequency weightings as filters, Cc, N_MV, a_w, VDV.

Source notes: ``/work/shared/reference/ride-comfort-standards.md`` section 3 (cited below as
"notes 3.x"); ISO 8041-1:2017 Annex B factors and Table 5 tolerances as transcribed in
``jmrplens/phonometry`` (``tests/reference_data/vibration.py``,
``src/phonometry/vibration/human/instrumentation.py``).  The standard texts were not
available.  What is **not confirmed** (notes 3.2-3.4 and 7):

* the EN 12299 Wb parameters (Q = 0.63 / 0.8 / 0.8, K = 0.4) come from two open-source
  implementations of EN 12299:2009 (``comfpy``, ``janiex/SimulinkMatlab``), not from the
  standard; EN 12299:2024 may have changed them.  The variant is therefore selectable
  (``"Wb_en12299"`` or the ISO 8041-1 ``"Wb"``);
* the Cc and N_MV formulas, the 5 s / 5 min evaluation and the comfort scales are [M]
  (widely reproduced, not read from EN 12299); the 95th-percentile interpolation rule is
  not specified in what was read (numpy's linear rule is used);
* the ISO 2631-1 formulas for VDV, MTVV (1 s linear running rms), crest factor and the
  1.5 / 1.75 / 9 thresholds are [M] except the crest-factor limit 9 [C].

Digital filters
---------------
Every weighting is the ISO 8041-1 product ``H_h·H_l·H_t·H_s`` (notes 3.1) of second-order
analog sections, each turned into one digital second-order section:

* the band-limiting high-pass ``H_h`` and the upward step ``H_s`` (flat at high
  frequency, corner frequencies <= 4 Hz) by the bilinear transform prewarped at their
  corner frequency;
* the a-v transition ``H_t`` (falling as 1/f up to the Nyquist frequency) and the
  band-limiting low-pass ``H_l`` (100 Hz, often near the Nyquist frequency) either the same
  way, or by a *magnitude-fitted* section: poles by the matched z-transform
  ``z = exp(s T)``, numerator from a linear least-squares fit of the squared magnitude
  ``|H|^2 = (B0 φ0 + B1 φ1 + B2 φ2) / (A0 φ0 + A1 φ1 + A2 φ2)`` (``φ1 = sin^2(ω/2)``,
  ``φ0 = 1 - φ1``, ``φ2 = 4 φ0 φ1``; the parametrisation of M. Vicanek, "Matched Second
  Order Digital Filters", 2016): B0 and B1 make the 0 Hz and Nyquist-frequency magnitudes
  exact, B2 is the least-squares fit of the relative error on 200 log-spaced frequencies
  from 0.5 Hz to ``min(fs/2, 200 Hz)``.

Of the four combinations the one is used whose magnitude stays inside the ISO 8041-1
Table 5 tolerance band from 0.1 Hz to 0.49 fs and has the smallest largest relative
error from 0.5 Hz to ``min(80 Hz, 0.45 fs)`` (:func:`weighting_design`; the error is
reported).  The bilinear transform alone compresses the frequency axis near the Nyquist
frequency (-58 % at 80 Hz for fs = 200 Hz); the selection keeps the error below 6 % at
fs = 200 Hz, 1.6 % at 400 Hz and 0.05 % from 800 Hz (tests/signal/test_comfort.py).

Gaps
----
A weighted signal is computed run by run between ``NaN`` gaps.  Each run starts with the
filter state at steady state for its first sample (``sosfilt_zi``), which removes the step
transient of a gravity offset, and its first :data:`SETTLE_S` seconds are ``NaN`` - at the
start of the log as after every gap.  Measured on band-limited noise (500 Hz, 40 trials):
without the mask the rms of the first 5 s is off by up to 78 % (Wd; 95th percentile 34 %),
from 3 s after the start by at most 0.2 %.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import lru_cache
from typing import Literal

import numpy as np
import pandas as pd

from carsway.errors import AnalysisError, ParameterError
from carsway.signal._common import as_records, as_signal, check_choice, check_fs, finite_runs

WeightingName = Literal["Wb", "Wb_en12299", "Wc", "Wd", "Wk"]
WbVariant = Literal["en12299", "iso8041"]
WB_VARIANTS: tuple[str, ...] = ("en12299", "iso8041")

#: EN 12299 running-rms time [s] of the continuous comfort and of the N_MV 5 s values (notes 3.3).
EN12299_TAU_S = 5.0
#: EN 12299 evaluation zone [s] of the mean comfort (sixty 5 s values, notes 3.3).
EN12299_ZONE_S = 300.0
#: ISO 2631-1 running-rms time [s] of the MTVV (notes 3.4).
MTVV_TAU_S = 1.0
#: ISO 2631-1 6.2.2: the basic (rms) method is valid up to this crest factor (notes 3.4, [C]).
BASIC_METHOD_MAX_CREST_FACTOR = 9.0
#: ISO 2631-1 6.3.3: additional methods are needed above these ratios (notes 3.4, [M]).
MTVV_RATIO_LIMIT = 1.5
VDV_RATIO_LIMIT = 1.75
#: Upper end [Hz] of the nominal frequency range of the whole-body weightings (ISO 8041-1 Table 1).
NOMINAL_RANGE_HZ = (0.5, 80.0)
#: Lowest sample rate [Hz] whose Nyquist frequency covers the nominal range.
MIN_FS_HZ = 2.0 * NOMINAL_RANGE_HZ[1]
#: Samples after a gap left NaN while the weighting filter settles [s] (5 time constants
#: of the 0.4 Hz, Q = 0.71 high-pass: 5 / (0.707 * 2 pi 0.4) = 2.8 s).
SETTLE_S = 3.0


# --------------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class WeightingParameters:
    """Parameters of an ISO 8041-1 weighting ``H_h·H_l·H_t·H_s`` (frequencies [Hz]).

    ``f3``/``f4``/``q4`` define the a-v transition (``None``: no transition stage),
    ``f5``/``q5``/``f6``/``q6`` the upward step (``None``: none), ``gain`` the factor K of
    ``H_t``, written in the ISO 8041-1 form where ``H_s`` tends to 1 at high frequency.
    """

    name: str
    f1: float
    f2: float
    q1: float
    f3: float | None
    f4: float | None
    q4: float | None
    f5: float | None
    q5: float | None
    f6: float | None
    q6: float | None
    gain: float
    source: str


_ISO = "ISO 8041-1:2017 Table 3 (notes 3.1, jmrplens/phonometry exposure.py _WEIGHTINGS)"
WEIGHTINGS: dict[str, WeightingParameters] = {
    "Wb": WeightingParameters("Wb", 0.4, 100.0, 2**-0.5, 16.0, 16.0, 0.55, 2.5, 0.9, 4.0, 0.95, 1.024,
                              _ISO + "; vertical, ISO 2631-4 rail"),
    # EN 12299 writes K = 0.4 with H_s normalised to 1 at 0 Hz; in the ISO form that is
    # K = 0.4 * (4 / 2.5)^2 = 1.024, the same filter (notes 3.2).
    "Wb_en12299": WeightingParameters("Wb_en12299", 0.4, 100.0, 0.71, 16.0, 16.0, 0.63, 2.5, 0.8, 4.0, 0.8,
                                      0.4 * (4.0 / 2.5) ** 2,
                                      "EN 12299:2009 as implemented by comfpy filters.py Wb and janiex "
                                      "env12299.m (notes 3.2, [C-2nd], not confirmed from the standard)"),
    "Wc": WeightingParameters("Wc", 0.4, 100.0, 2**-0.5, 8.0, 8.0, 0.63, None, None, None, None, 1.0,
                              _ISO + "; seat back x"),
    "Wd": WeightingParameters("Wd", 0.4, 100.0, 2**-0.5, 2.0, 2.0, 0.63, None, None, None, None, 1.0,
                              _ISO + "; horizontal x/y (EN 12299 identical, notes 3.2)"),
    "Wk": WeightingParameters("Wk", 0.4, 100.0, 2**-0.5, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91, 1.0,
                              _ISO + "; vertical, ISO 2631-1 seated"),
}
WEIGHTING_NAMES: tuple[str, ...] = tuple(WEIGHTINGS)

#: ISO 8041-1:2017 Table 4 transition frequencies of the whole-body weightings [Hz]
#: (10^(k/10), k = -6, -2, 18, 22; phonometry instrumentation.py).
TABLE4_TRANSITIONS_HZ = tuple(10.0 ** (k / 10.0) for k in (-6, -2, 18, 22))
#: ISO 8041-1:2017 Table 5 magnitude tolerances [%]: central region, skirts, tails
#: (upper, lower; -100 = unconstrained below).  phonometry instrumentation.py.
TABLE5_TOLERANCE_PCT = {"central": (12.0, -11.0), "skirt": (26.0, -21.0), "tail": (26.0, -100.0)}


def weighting_parameters(weighting: str) -> WeightingParameters:
    """The parameters of a weighting.

    Parameters
    ----------
    weighting : {"Wb", "Wb_en12299", "Wc", "Wd", "Wk"}

    Returns
    -------
    WeightingParameters
    """
    check_choice(weighting, WEIGHTING_NAMES, "weighting")
    return WEIGHTINGS[weighting]


def vertical_weighting(wb_variant: str) -> str:
    """The vertical weighting name of a Wb variant.

    Parameters
    ----------
    wb_variant : {"en12299", "iso8041"}
        EN 12299:2009 parameters (``"Wb_en12299"``, not confirmed) or ISO 8041-1 (``"Wb"``).

    Returns
    -------
    str
    """
    check_choice(wb_variant, WB_VARIANTS, "wb_variant")
    return "Wb_en12299" if wb_variant == "en12299" else "Wb"


def iso8041_tolerance_pct(freq_hz) -> tuple[np.ndarray, np.ndarray]:
    """ISO 8041-1:2017 Table 5 band ``(upper, lower)`` [%] of the whole-body weightings.

    Parameters
    ----------
    freq_hz : array_like
        Frequencies [Hz].

    Returns
    -------
    upper, lower : numpy.ndarray
        Allowed deviation of the weighting factor [%].

    Notes
    -----
    Central region ``ft2 <= f <= ft3`` (0.631-63.1 Hz) +12 / -11 %; skirts
    (0.251-0.631 Hz, 63.1-158.5 Hz) +26 / -21 %; tails +26 % with no lower limit
    (-100 %).  Transitions of Table 4 (notes 3.1; phonometry ``instrumentation.py``).
    """
    f = np.asarray(freq_hz, dtype=float)
    ft1, ft2, ft3, ft4 = TABLE4_TRANSITIONS_HZ
    upper = np.full(f.shape, TABLE5_TOLERANCE_PCT["tail"][0])
    lower = np.full(f.shape, TABLE5_TOLERANCE_PCT["tail"][1])
    skirt = ((f > ft1) & (f < ft2)) | ((f > ft3) & (f < ft4))
    central = (f >= ft2) & (f <= ft3)
    upper[skirt], lower[skirt] = TABLE5_TOLERANCE_PCT["skirt"]
    upper[central], lower[central] = TABLE5_TOLERANCE_PCT["central"]
    return upper, lower


# --------------------------------------------------------------------------- analog design goal


def _stages(p: WeightingParameters) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Analog sections ``(kind, b, a)`` as polynomials in s (highest power first)."""
    w = 2 * np.pi
    w1, w2 = w * p.f1, w * p.f2
    out = [("highpass", np.array([1.0, 0.0, 0.0]), np.array([1.0, w1 / p.q1, w1 * w1])),
           ("lowpass", np.array([w2 * w2]), np.array([1.0, w2 / p.q1, w2 * w2]))]
    if p.f4 is not None:
        w3, w4 = w * p.f3, w * p.f4
        # K (1 + s/w3) / (1 + s/(Q4 w4) + s^2/w4^2) = K w4^2/w3 (s + w3) / (s^2 + s w4/Q4 + w4^2)
        out.append(("transition", np.array([p.gain * w4 * w4 / w3, p.gain * w4 * w4]),
                    np.array([1.0, w4 / p.q4, w4 * w4])))
    elif p.gain != 1.0:
        out.append(("gain", np.array([p.gain]), np.array([1.0])))
    if p.f6 is not None:
        w5, w6 = w * p.f5, w * p.f6
        # (1 + s/(Q5 w5) + s^2/w5^2) / (1 + s/(Q6 w6) + s^2/w6^2) (w5/w6)^2
        out.append(("step", np.array([1.0, w5 / p.q5, w5 * w5]), np.array([1.0, w6 / p.q6, w6 * w6])))
    return out


def weighting_response(weighting: str, freq_hz) -> np.ndarray:
    """Complex design-goal (analog) response ``H(j 2 pi f)`` of a weighting [-].

    Parameters
    ----------
    weighting : {"Wb", "Wb_en12299", "Wc", "Wd", "Wk"}
    freq_hz : array_like
        Frequencies [Hz].

    Returns
    -------
    numpy.ndarray of complex

    Notes
    -----
    ISO 8041-1:2017 clause 5.6 / ISO 2631-1:1997 Annex A (notes 3.1):
    ``H_h = 1/(1 + √2 ω1/s + (ω1/s)^2)``, ``H_l = 1/(1 + √2 s/ω2 + (s/ω2)^2)``,
    ``H_t = K (1 + s/ω3)/(1 + s/(Q4 ω4) + (s/ω4)^2)``,
    ``H_s = (1 + s/(Q5 ω5) + (s/ω5)^2)/(1 + s/(Q6 ω6) + (s/ω6)^2) (ω5/ω6)^2``.
    Reproduces the Annex B factors to their 4 printed figures (tests).
    """
    p = weighting_parameters(weighting)
    s = 2j * np.pi * np.asarray(freq_hz, dtype=float)
    h = np.ones(s.shape, dtype=complex)
    for _, b, a in _stages(p):
        h = h * np.polyval(b, s) / np.polyval(a, s)
    return h


# --------------------------------------------------------------------------- digital design


def _pad3(c) -> np.ndarray:
    c = np.asarray(c, dtype=float)
    return np.concatenate([c, np.zeros(3 - c.size)])


def _bilinear(b, a, fs: float, f_warp: float) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear transform ``s = c (z - 1)/(z + 1)`` with ``c`` prewarping ``f_warp`` [Hz]."""
    import scipy.signal  # imported where used: it costs 0.8 s, and most analyses need no weighting filter

    wp = 2 * np.pi * min(f_warp, 0.4 * fs)
    c = wp / np.tan(wp / (2 * fs))
    bz, az = scipy.signal.bilinear(b, a, fs=c / 2.0)
    return _pad3(bz), _pad3(az)


def _phi(w: np.ndarray) -> np.ndarray:
    s2 = np.sin(w / 2.0) ** 2
    return np.stack([1.0 - s2, s2, 4.0 * (1.0 - s2) * s2], axis=-1)


def _magnitude_fitted(b, a, fs: float, f_hi: float, pin_nyquist: bool) -> tuple[np.ndarray, np.ndarray]:
    """Matched-z poles and a least-squares numerator fitted to the analog |H|^2 (module docstring)."""
    poles = np.roots(a)
    az = _pad3(np.real(np.poly(np.exp(poles / fs))))
    A = np.array([(az[0] + az[1] + az[2]) ** 2, (az[0] - az[1] + az[2]) ** 2, -4 * az[0] * az[2]])
    f = np.logspace(np.log10(0.5), np.log10(min(0.5 * fs, f_hi)), 200)
    phi = _phi(2 * np.pi * f / fs)

    def h2(ff):
        return np.abs(np.polyval(b, 2j * np.pi * ff) / np.polyval(a, 2j * np.pi * ff)) ** 2

    den = phi @ A
    target = h2(f) * den
    wts = 1.0 / target  # relative error
    b0_sq = float(h2(0.0)) * A[0]  # 0 Hz held exact
    target = target - b0_sq * phi[:, 0]
    if pin_nyquist:
        B1 = float(h2(0.5 * fs)) * A[1]
        target = target - B1 * phi[:, 1]
        B2 = float(np.sum(phi[:, 2] * wts * wts * target) / np.sum((phi[:, 2] * wts) ** 2))
    else:
        (B1, B2), *_ = np.linalg.lstsq(phi[:, 1:] * wts[:, None], target * wts, rcond=None)
    s0, s1 = np.sqrt(max(b0_sq, 0.0)), np.sqrt(max(B1, 0.0))
    half = 0.5 * (s0 + s1)
    disc = half * half + B2
    if disc < 0:
        raise ArithmeticError("no real numerator")
    r = np.sqrt(disc)
    bz = np.array([0.5 * (half + r), 0.5 * (s0 - s1), 0.5 * (half - r)])
    return bz, az


@dataclass(frozen=True)
class WeightingDesign:
    """A digital realisation of a weighting at one sample rate.

    Attributes
    ----------
    weighting : str
    fs_hz : float
    sos : numpy.ndarray
        Second-order sections (read-only).
    methods : dict
        Per stage ``"bilinear"`` or ``"magnitude-fitted"``.
    max_error_pct : float
        Largest ``| |H_d|/|H_a| - 1 |`` [%] from 0.5 Hz to :attr:`evaluated_to_hz`.
    evaluated_to_hz : float
        ``min(80 Hz, 0.45 fs)``.
    """

    weighting: str
    fs_hz: float
    sos: np.ndarray
    methods: dict
    max_error_pct: float
    evaluated_to_hz: float


def _grid(lo: float, hi: float, n: int = 400) -> np.ndarray:
    return np.logspace(np.log10(lo), np.log10(hi), n)


@lru_cache(maxsize=128)
def _design(weighting: str, fs: float) -> WeightingDesign:
    import scipy.signal  # lazily, as in _bilinear

    p = WEIGHTINGS[weighting]
    stages = _stages(p)
    f_top = min(NOMINAL_RANGE_HZ[1], 0.45 * fs)
    f_score = _grid(NOMINAL_RANGE_HZ[0], f_top)
    f_env = _grid(0.1, 0.49 * fs)
    up, lo = iso8041_tolerance_pct(f_env)
    ha_score = np.abs(weighting_response(weighting, f_score))
    ha_env = np.abs(weighting_response(weighting, f_env))
    best = None
    options = ("bilinear", "magnitude-fitted", "magnitude-fitted, Nyquist held")
    for how_t, how_l in itertools.product(options, options):
        sos, methods = [], {}
        try:
            for kind, b, a in stages:
                how = how_t if kind == "transition" else how_l if kind == "lowpass" else "bilinear"
                if kind == "gain":
                    bz, az = _pad3(b), np.array([1.0, 0.0, 0.0])
                elif how != "bilinear":
                    bz, az = _magnitude_fitted(b, a, fs, 2.0 * p.f2, pin_nyquist=how.endswith("held"))
                else:
                    f0 = np.sqrt(np.sqrt(abs(a[-1] * b[-1]))) / (2 * np.pi) if kind == "step" \
                        else np.sqrt(a[-1]) / (2 * np.pi)
                    bz, az = _bilinear(b, a, fs, f0)
                methods[kind] = how
                sos.append(np.concatenate([bz / az[0], az / az[0]]))
        except ArithmeticError:
            continue
        sos = np.array(sos)
        _, h_env = scipy.signal.sosfreqz(sos, worN=f_env, fs=fs)
        dev = (np.abs(h_env) / ha_env - 1.0) * 100.0
        if np.any(dev > up) or np.any(dev < lo):
            continue
        _, h = scipy.signal.sosfreqz(sos, worN=f_score, fs=fs)
        err = float(np.max(np.abs(np.abs(h) / ha_score - 1.0)) * 100.0)
        if best is None or err < best[0]:
            best = (err, sos, methods)
    if best is None:
        raise AnalysisError(
            f"no digital realisation of {weighting} at fs_hz={fs:g} stays within the ISO 8041-1 "
            f"Table 5 tolerances; record at {MIN_FS_HZ:g} Hz or more"
        )
    err, sos, methods = best
    sos.setflags(write=False)
    return WeightingDesign(weighting, fs, sos, methods, err, float(f_top))


def weighting_design(weighting: str, fs_hz: float) -> WeightingDesign:
    """The digital weighting filter used at ``fs_hz`` (cached), with its accuracy.

    Parameters
    ----------
    weighting : {"Wb", "Wb_en12299", "Wc", "Wd", "Wk"}
    fs_hz : float
        Sample rate [Hz].

    Returns
    -------
    WeightingDesign

    Raises
    ------
    ParameterError
        Unknown weighting or bad sample rate.
    AnalysisError
        No realisation meets the ISO 8041-1 Table 5 tolerances at this rate.

    Notes
    -----
    Method in the module docstring (bilinear transform with prewarping, or
    magnitude-fitted sections where the bilinear transform's frequency compression near
    the Nyquist frequency is too large).
    """
    check_choice(weighting, WEIGHTING_NAMES, "weighting")
    return _design(weighting, check_fs(fs_hz))


def weighting_sos(weighting: str, fs_hz: float) -> np.ndarray:
    """Second-order sections of the digital weighting (a writable copy).

    Parameters
    ----------
    weighting : {"Wb", "Wb_en12299", "Wc", "Wd", "Wk"}
    fs_hz : float
        Sample rate [Hz].

    Returns
    -------
    numpy.ndarray
        ``(n_sections, 6)``, for ``scipy.signal.sosfilt``.
    """
    return weighting_design(weighting, fs_hz).sos.copy()


def check_comfort_rate(fs_hz: float) -> None:
    """Refuse a sample rate whose Nyquist frequency does not reach 80 Hz.

    Parameters
    ----------
    fs_hz : float
        Sample rate [Hz].

    Raises
    ------
    AnalysisError
        ``fs_hz < 160 Hz``: the 0.5-80 Hz nominal range of the whole-body weightings
        (ISO 8041-1 Table 1; ISO 2631-1) cannot be covered.
    """
    fs = check_fs(fs_hz)
    if fs < MIN_FS_HZ:
        raise AnalysisError(
            f"sample rate {fs:g} Hz cannot cover the {NOMINAL_RANGE_HZ[0]:g}-{NOMINAL_RANGE_HZ[1]:g} Hz "
            f"range of the comfort weightings (ISO 8041-1 Table 1; Nyquist {fs / 2:g} Hz); "
            f"record at {MIN_FS_HZ:g} Hz or more"
        )


# --------------------------------------------------------------------------- filtering


class WeightingFilter:
    """Streaming weighting filter: feed consecutive blocks, get the weighted blocks.

    The filter state is carried across blocks (so a log analysed block by block gives
    the same samples as one pass).  ``NaN`` input gives ``NaN`` output; at the first
    sample and after every gap the filter restarts at steady state for the first new
    sample and the next :data:`SETTLE_S` seconds are ``NaN`` (module docstring).

    Parameters
    ----------
    weighting : str
    fs_hz : float
    """

    def __init__(self, weighting: str, fs_hz: float):
        import scipy.signal  # lazily, as in _bilinear

        self.design = weighting_design(weighting, fs_hz)
        self.sos = self.design.sos.copy()
        self._zi0 = scipy.signal.sosfilt_zi(self.sos)
        self._zi = None
        self._settle_n = int(np.ceil(SETTLE_S * fs_hz))
        self._mask_left = 0

    def process(self, x) -> np.ndarray:
        """Weight the next block ``x`` [m/s^2]; returns the weighted block [m/s^2]."""
        import scipy.signal  # lazily, as in _bilinear

        x = as_signal(x)
        out = np.full(x.shape, np.nan)
        finite = np.isfinite(x)
        for start, stop in finite_runs(finite):
            if start > 0 or self._zi is None:
                # the very first sample, or after a gap: restart at steady state and settle
                self._mask_left = self._settle_n
                self._zi = self._zi0 * x[start]
            y, self._zi = scipy.signal.sosfilt(self.sos, x[start:stop], zi=self._zi)
            if self._mask_left:
                k = min(self._mask_left, y.size)
                y[:k] = np.nan
                self._mask_left -= k
            out[start:stop] = y
        if x.size and not finite[-1]:
            self._zi = None  # the next block starts after a gap
        return out


def weighted_acceleration(x, fs_hz: float, weighting: str) -> np.ndarray:
    """Frequency-weighted acceleration [m/s^2] of a whole signal (causal, NaN-aware).

    Parameters
    ----------
    x : array_like
        Acceleration [m/s^2]; NaN marks gaps.
    fs_hz : float
        Sample rate [Hz].
    weighting : {"Wb", "Wb_en12299", "Wc", "Wd", "Wk"}

    Returns
    -------
    numpy.ndarray
        Same length; NaN in gaps and for :data:`SETTLE_S` after the start and each gap.
    """
    return WeightingFilter(weighting, fs_hz).process(x)


# --------------------------------------------------------------------------- metrics


def running_rms(aw, fs_hz: float, tau_s: float, step_s: float | None = None):
    """Running rms with linear integration (ISO 2631-1 6.3.1 eq. (2), [M]).

    Parameters
    ----------
    aw : array_like
        Weighted acceleration [m/s^2]; NaN marks gaps.
    fs_hz : float
        Sample rate [Hz].
    tau_s : float
        Integration time τ [s] (1 s for the MTVV, 5 s for EN 12299 Cc).
    step_s : float, optional
        Evaluation step [s]; default every sample.

    Notes
    -----
    ``a(t0) = sqrt((1/τ) ∫_{t0-τ}^{t0} a_w^2 dt)``; windows touching NaN are NaN.

    Returns
    -------
    time_s, rms_mps2 : numpy.ndarray
        Window end times [s] (sample ``k`` at ``k/fs``, the window ending after it) and values.
    """
    aw = as_signal(aw, "aw")
    fs = check_fs(fs_hz)
    step = 1 if step_s is None else max(1, int(round(step_s * fs)))
    ends, val = _running_rms_idx(aw, int(round(tau_s * fs)), step)
    return ends / fs, val


def _running_rms_idx(aw: np.ndarray, n: int, step: int = 1):
    """Running rms over ``n`` samples: exclusive window-end indices and values (NaN-aware)."""
    if n < 1 or aw.size < n:
        return np.empty(0, np.int64), np.empty(0)
    finite = np.isfinite(aw)
    sq = np.where(finite, aw * aw, 0.0)
    cs = np.concatenate(([0.0], np.cumsum(sq)))
    ends = np.arange(n, aw.size + 1, step)
    val = np.sqrt(np.maximum(cs[ends] - cs[ends - n], 0.0) / n)
    if not finite.all():
        bad = np.concatenate(([0], np.cumsum(~finite, dtype=np.int64)))
        val[(bad[ends] - bad[ends - n]) > 0] = np.nan
    return ends, val


@dataclass(frozen=True)
class ContinuousComfortResult:
    """EN 12299 continuous comfort Cc(t) of one direction.

    ``time_s`` are window ends [s] (relative to sample 0), ``cc_mps2`` the 5 s rms of the
    weighted acceleration [m/s^2].
    """

    time_s: np.ndarray
    cc_mps2: np.ndarray
    weighting: str
    tau_s: float

    def to_pandas(self) -> pd.DataFrame:
        return pd.DataFrame({"time_s": self.time_s, "cc_mps2": self.cc_mps2})


def continuous_comfort(x, fs_hz: float, direction: str, wb_variant: str = "en12299",
                       step_s: float = 1.0) -> ContinuousComfortResult:
    """EN 12299 continuous comfort Cc_x, Cc_y or Cc_z of a floor acceleration [m/s^2].

    Parameters
    ----------
    x : array_like
        Acceleration [m/s^2] (gravity may be included; the weighting removes it).
    fs_hz : float
        Sample rate [Hz] (>= 160 Hz).
    direction : {"longitudinal", "lateral", "vertical"}
        Wd for x and y, Wb for z.
    wb_variant : {"en12299", "iso8041"}
        Which Wb (module docstring; the EN 12299 parameters are not confirmed).
    step_s : float
        Evaluation step [s] (1 s in the literature, [M]).

    Returns
    -------
    ContinuousComfortResult

    Notes
    -----
    ``Cc(t) = sqrt((1/τ) ∫_{t-τ}^{t} a_W^2(s) ds)``, τ = 5 s (EN 12299 6.7.1 as reproduced
    in notes 3.3, [M]).
    """
    check_comfort_rate(fs_hz)
    w = en12299_weighting(direction, wb_variant)
    t, cc = running_rms(weighted_acceleration(x, fs_hz, w), fs_hz, EN12299_TAU_S, step_s)
    return ContinuousComfortResult(t, cc, w, EN12299_TAU_S)


def en12299_weighting(direction: str, wb_variant: str = "en12299") -> str:
    """EN 12299 floor weighting of a direction: Wd (x, y), Wb (z) (notes 3.3).

    Parameters
    ----------
    direction : {"longitudinal", "lateral", "vertical"}
    wb_variant : {"en12299", "iso8041"}

    Returns
    -------
    str
    """
    check_choice(direction, ("longitudinal", "lateral", "vertical"), "direction")
    return vertical_weighting(wb_variant) if direction == "vertical" else "Wd"


def iso2631_weighting(direction: str, vertical: str = "Wb") -> str:
    """ISO 2631 weighting of a direction: Wd (x, y); Wb (ISO 2631-4 rail) or Wk (ISO 2631-1) for z.

    Parameters
    ----------
    direction : {"longitudinal", "lateral", "vertical"}
    vertical : {"Wb", "Wk"}

    Returns
    -------
    str
    """
    check_choice(direction, ("longitudinal", "lateral", "vertical"), "direction")
    check_choice(vertical, ("Wb", "Wk"), "vertical weighting")
    return vertical if direction == "vertical" else "Wd"


def mean_comfort_nmv(a_xp95_mps2, a_yp95_mps2, a_zp95_mps2):
    """EN 12299 mean comfort, standard (floor) method [-].

    Parameters
    ----------
    a_xp95_mps2, a_yp95_mps2, a_zp95_mps2 : float or array_like
        95th percentiles [m/s^2] of the 5 s rms values of a zone.

    Returns
    -------
    float or numpy.ndarray

    Notes
    -----
    ``N_MV = 6 sqrt(a_XP95^2 + a_YP95^2 + a_ZP95^2)`` with the 95th percentiles [m/s^2] of
    the 5 s rms of the Wd (x, y) and Wb (z) weighted floor accelerations in a 5 min zone
    (EN 12299 6.7.2 as reproduced in notes 3.3, [M]).  A missing axis may be passed as 0
    (the result is then a lower bound).
    """
    ax, ay, az = (np.asarray(v, dtype=float) for v in (a_xp95_mps2, a_yp95_mps2, a_zp95_mps2))
    return 6.0 * np.sqrt(ax * ax + ay * ay + az * az)


#: EN 12299 comfort scale of N (notes 3.3, [M]): upper limits and labels.
N_SCALE = ((1.0, "very comfortable"), (2.0, "comfortable"), (4.0, "medium"),
           (5.0, "uncomfortable"), (np.inf, "very uncomfortable"))
#: EN 12299 Cc scale [m/s^2] (notes 3.3, [M]).
CC_SCALE = ((0.20, "very comfortable"), (0.30, "comfortable"), (0.40, "medium"),
            (np.inf, "less comfortable"))
#: ISO 2631-1 Annex C comfort reactions [m/s^2] (overlapping ranges, notes 3.4, [M]).
ISO2631_REACTIONS = ((0.0, 0.315, "not uncomfortable"), (0.315, 0.63, "a little uncomfortable"),
                     (0.5, 1.0, "fairly uncomfortable"), (0.8, 1.6, "uncomfortable"),
                     (1.25, 2.5, "very uncomfortable"), (2.0, np.inf, "extremely uncomfortable"))


def _scale(value, scale) -> str | None:
    if value is None or not np.isfinite(value):
        return None
    return next(label for limit, label in scale if value < limit)


def nmv_grade(n_mv) -> str | None:
    """EN 12299 label of a mean-comfort value (< 1 very comfortable ... >= 5 very uncomfortable).

    Parameters
    ----------
    n_mv : float or None

    Returns
    -------
    str or None
        None for a missing or non-finite value.
    """
    return _scale(n_mv, N_SCALE)


def cc_grade(cc_mps2) -> str | None:
    """EN 12299 label of a continuous-comfort value (scale [M], notes 3.3).

    Parameters
    ----------
    cc_mps2 : float or None
        Cc [m/s^2].

    Returns
    -------
    str or None
    """
    return _scale(cc_mps2, CC_SCALE)


def iso2631_reaction(a_mps2) -> str | None:
    """ISO 2631-1 Annex C likely reaction(s) to a weighted rms ("a / b" in overlaps).

    Parameters
    ----------
    a_mps2 : float or None
        Weighted rms or total value [m/s^2].

    Returns
    -------
    str or None
    """
    if a_mps2 is None or not np.isfinite(a_mps2):
        return None
    hits = [label for lo, hi, label in ISO2631_REACTIONS if lo <= a_mps2 < hi]
    return " / ".join(hits)


@dataclass(frozen=True)
class Iso2631Result:
    """ISO 2631-1 basic and additional evaluation of one weighted acceleration.

    Attributes
    ----------
    weighting : str
    a_w_mps2 : float
        rms of the weighted acceleration over the valid samples [m/s^2].
    peak_mps2 : float
        Largest |a_w(t)| [m/s^2].
    crest_factor : float
        ``peak / a_w``.
    vdv_mps1p75 : float
        Vibration dose value ``(∫ a_w^4 dt)^(1/4)`` over the valid samples [m/s^1.75].
    mtvv_mps2 : float
        Maximum transient vibration value: the largest 1 s running rms [m/s^2].
    duration_s : float
        Length of the valid samples [s].
    mtvv_ratio, vdv_ratio : float
        ``MTVV / a_w`` and ``VDV / (a_w T^(1/4))``.
    basic_method_valid : bool
        Crest factor <= 9 and both ratios below 1.5 / 1.75 (ISO 2631-1 6.2.2, 6.3.3).
    """

    weighting: str
    a_w_mps2: float
    peak_mps2: float
    crest_factor: float
    vdv_mps1p75: float
    mtvv_mps2: float
    duration_s: float
    mtvv_ratio: float
    vdv_ratio: float
    basic_method_valid: bool

    def to_pandas(self) -> pd.DataFrame:
        return pd.DataFrame([self.__dict__])


def iso2631_summary(a_w_mps2, peak_mps2, vdv_mps1p75, mtvv_mps2, duration_s, weighting) -> Iso2631Result:
    """Assemble an :class:`Iso2631Result` from its basic quantities (ratios per ISO 2631-1 6.3.3).

    Parameters
    ----------
    a_w_mps2, peak_mps2, mtvv_mps2 : float
        Weighted rms, largest |a_w| and MTVV [m/s^2].
    vdv_mps1p75 : float
        VDV [m/s^1.75].
    duration_s : float
        Duration of the evaluated samples [s].
    weighting : str

    Returns
    -------
    Iso2631Result
    """
    aw = float(a_w_mps2)
    ok = aw > 0 and np.isfinite(aw)
    cf = float(peak_mps2) / aw if ok else np.nan
    mr = float(mtvv_mps2) / aw if ok else np.nan
    vr = float(vdv_mps1p75) / (aw * duration_s ** 0.25) if ok and duration_s > 0 else np.nan
    valid = bool(ok and cf <= BASIC_METHOD_MAX_CREST_FACTOR and mr <= MTVV_RATIO_LIMIT
                 and vr <= VDV_RATIO_LIMIT)
    return Iso2631Result(weighting, aw, float(peak_mps2), cf, float(vdv_mps1p75), float(mtvv_mps2),
                         float(duration_s), mr, vr, valid)


def iso2631_evaluation(x, fs_hz: float, weighting: str) -> Iso2631Result:
    """ISO 2631-1 a_w, crest factor, VDV and MTVV of one acceleration signal [m/s^2].

    Parameters
    ----------
    x : array_like
        Acceleration [m/s^2]; NaN marks gaps (excluded; VDV is then over the valid part only).
    fs_hz : float
        Sample rate [Hz] (>= 160 Hz).
    weighting : {"Wb", "Wb_en12299", "Wc", "Wd", "Wk"}

    Returns
    -------
    Iso2631Result

    Raises
    ------
    AnalysisError
        Too low a sample rate, or no valid weighted sample.

    Notes
    -----
    ISO 2631-1:1997 6.2.1 (rms), 6.2.2 (crest factor), 6.3.1 (running rms, τ = 1 s,
    MTVV), 6.3.2 (VDV = (∫ a_w^4 dt)^(1/4)), as reproduced in notes 3.4 [M].
    """
    check_comfort_rate(fs_hz)
    aw = weighted_acceleration(x, fs_hz, weighting)
    ok = np.isfinite(aw)
    if not ok.any():
        raise AnalysisError("no valid weighted sample (the signal is all gaps or shorter than the settling time)")
    v = aw[ok]
    _, rr = running_rms(aw, fs_hz, MTVV_TAU_S)
    mtvv = float(np.nanmax(rr)) if rr.size and np.isfinite(rr).any() else np.nan
    return iso2631_summary(np.sqrt(np.mean(v * v)), np.max(np.abs(v)), (np.sum(v ** 4) / fs_hz) ** 0.25,
                           mtvv, v.size / fs_hz, weighting)


# --------------------------------------------------------------------------- per-record helpers


def record_metrics(weighted_records_2d, fs_hz: float, tail=None, mtvv_tau_s: float = MTVV_TAU_S):
    """Per-record rms, peak, fourth-power integral and MTVV of weighted records.

    Parameters
    ----------
    weighted_records_2d : array_like
        Consecutive records of a weighted acceleration [m/s^2], one per row.
    fs_hz : float
        Sample rate [Hz].
    tail : ndarray, optional
        The last ``round(mtvv_tau_s fs) - 1`` weighted samples before the first record
        (from the previous call), so that 1 s windows crossing record boundaries count.
    mtvv_tau_s : float
        Running-rms time of the MTVV [s].

    Returns
    -------
    metrics : dict of str to ndarray
        ``rms_mps2``, ``peak_mps2``, ``a4_integral_m4ps7`` (``Σ a^4 / fs``, to be summed for
        a VDV), ``mtvv_mps2`` (largest 1 s rms over windows ending in the record); NaN for
        records holding a NaN (MTVV: NaN only if no window is valid).
    tail : ndarray
        Pass to the next call.
    """
    rec = as_records(weighted_records_2d, "weighted_records_2d")
    fs = check_fs(fs_hz)
    n_rec, m = rec.shape
    nw = max(1, int(round(mtvv_tau_s * fs)))
    valid = np.all(np.isfinite(rec), axis=1)
    with np.errstate(invalid="ignore"):
        rms = np.where(valid, np.sqrt(np.mean(rec * rec, axis=1)), np.nan) if m else np.full(n_rec, np.nan)
        peak = np.where(valid, np.max(np.abs(rec), axis=1), np.nan) if m else np.full(n_rec, np.nan)
        a4 = np.where(valid, np.sum(rec ** 4, axis=1) / fs, np.nan)
    if tail is None:
        tail = np.full(nw - 1, np.nan)
    flat = np.concatenate([np.asarray(tail, float)[-(nw - 1):] if nw > 1 else np.empty(0), rec.ravel()])
    pre = flat.size - rec.size
    ends, rr = _running_rms_idx(flat, nw)
    mtvv = np.full(n_rec, np.nan)
    if rr.size and m:
        # the window ending with flat sample e-1 belongs to the record holding that sample
        owner = (ends - 1 - pre) // m
        keep = (owner >= 0) & np.isfinite(rr)
        if keep.any():
            tmp = np.full(n_rec, -np.inf)
            np.maximum.at(tmp, owner[keep], rr[keep])
            mtvv = np.where(np.isfinite(tmp), tmp, np.nan)
    new_tail = flat[-(nw - 1):] if nw > 1 else np.empty(0)
    return {"rms_mps2": rms, "peak_mps2": peak, "a4_integral_m4ps7": a4, "mtvv_mps2": mtvv}, new_tail


@dataclass(frozen=True)
class MeanComfortZone:
    """N_MV of one 5 min zone (EN 12299 standard method)."""

    zone: int
    start_s: float
    end_s: float
    a_xp95_mps2: float | None
    a_yp95_mps2: float | None
    a_zp95_mps2: float | None
    n_mv: float | None
    grade: str | None
    note: str | None = None


def mean_comfort_zones(rms5_x, rms5_y, rms5_z, start_s, record_s: float = EN12299_TAU_S,
                       zone_s: float = EN12299_ZONE_S) -> list[MeanComfortZone]:
    """N_MV per consecutive 5 min zone from per-record 5 s rms values.

    Parameters
    ----------
    rms5_x, rms5_y, rms5_z : array_like or None
        5 s rms [m/s^2] of the Wd (x, y) / Wb (z) weighted floor acceleration, one per
        record (NaN for an invalid record); None for an axis not measured (then the
        zone's N_MV is a lower bound, said in ``note``).
    start_s : array_like
        Record start times [s].
    record_s, zone_s : float
        5 s records, 300 s zones (sixty values each, notes 3.3).

    Returns
    -------
    list of MeanComfortZone
        A zone is evaluated only when it is complete and all its records are valid
        (a percentile over a zone with holes is not the standard's); otherwise ``n_mv``
        is None and ``note`` says why.  A trailing partial zone is reported unevaluated.
    """
    if abs(record_s - EN12299_TAU_S) > 1e-9:
        raise ParameterError(f"record_s={record_s!r}: EN 12299 mean comfort needs 5 s records")
    per = int(round(zone_s / record_s))
    axes = {"x": rms5_x, "y": rms5_y, "z": rms5_z}
    arrays = {k: None if v is None else np.asarray(v, float) for k, v in axes.items()}
    present = [k for k, v in arrays.items() if v is not None]
    if not present:
        raise ParameterError("mean comfort needs at least one axis")
    n = arrays[present[0]].size
    start = np.asarray(start_s, float)
    missing = [k for k in "xyz" if arrays[k] is None]
    out = []
    for z, i0 in enumerate(range(0, n, per)):
        i1 = min(n, i0 + per)
        t0 = float(start[i0])
        t1 = float(start[i1 - 1] + record_s)
        if i1 - i0 < per:
            out.append(MeanComfortZone(z, t0, t1, None, None, None, None, None,
                                       f"partial zone ({i1 - i0} of {per} records) not evaluated"))
            continue
        p95 = {}
        bad = False
        for k in "xyz":
            if arrays[k] is None:
                p95[k] = None
                continue
            seg = arrays[k][i0:i1]
            if not np.all(np.isfinite(seg)):
                bad = True
                break
            p95[k] = float(np.percentile(seg, 95))
        if bad:
            out.append(MeanComfortZone(z, t0, t1, None, None, None, None, None,
                                       "zone holds invalid records (gaps or filter settling); not evaluated"))
            continue
        n_mv = float(mean_comfort_nmv(*(p95[k] or 0.0 for k in "xyz")))
        note = (f"axis {', '.join(missing)} not measured: N_MV from {', '.join(present)} only "
                f"(a lower bound)") if missing else None
        out.append(MeanComfortZone(z, t0, t1, p95["x"], p95["y"], p95["z"], n_mv, nmv_grade(n_mv), note))
    return out


def zones_to_pandas(zones: list[MeanComfortZone]) -> pd.DataFrame:
    """One row per zone.

    Parameters
    ----------
    zones : list of MeanComfortZone

    Returns
    -------
    pandas.DataFrame
    """
    return pd.DataFrame([z.__dict__ for z in zones])


__all__ = [
    "BASIC_METHOD_MAX_CREST_FACTOR", "ContinuousComfortResult", "EN12299_TAU_S", "EN12299_ZONE_S",
    "Iso2631Result", "MIN_FS_HZ", "MTVV_TAU_S", "MeanComfortZone", "SETTLE_S", "WB_VARIANTS",
    "WEIGHTINGS", "WEIGHTING_NAMES", "WeightingDesign", "WeightingFilter", "WeightingParameters",
    "cc_grade", "check_comfort_rate", "continuous_comfort", "en12299_weighting", "iso2631_evaluation",
    "iso2631_reaction", "iso2631_summary", "iso2631_weighting", "iso8041_tolerance_pct",
    "mean_comfort_nmv", "mean_comfort_zones", "nmv_grade", "record_metrics", "running_rms",
    "vertical_weighting", "weighted_acceleration", "weighting_design", "weighting_parameters",
    "weighting_response", "weighting_sos", "zones_to_pandas",
]
