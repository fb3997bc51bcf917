"""Sperling ride index W per GB/T 5599-2019 (and the UIC/ORE weighting-filter form, labelled).

Source notes: ``/work/shared/reference/ride-comfort-standards.md`` (sections 1-2 and 5.1),
cited below as "notes section N".  The standard text itself was not available; what it
leaves open and what carsway chose is listed in :func:`sperling_of_records`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd

from carsway.errors import AnalysisError, ParameterError
from carsway.signal._common import (
    DETRENDS,
    DIRECTIONS,
    as_records,
    as_signal,
    check_choice,
    check_fs,
    chunk_rows,
    detrend_rows,
    seconds_to_samples,
)

SperlingMethod = Literal["gbt5599", "filter"]
METHODS: tuple[str, ...] = ("gbt5599", "filter")

#: Constant of the per-line formula with A in m/s^2: 0.896 * 100**0.3 = 3.5670, rounded (notes section 1.2).
SPERLING_CONSTANT = 3.57
#: Evaluation band of GB/T 5599-2019 [Hz] (notes section 1.2/1.4).
STANDARD_BAND_HZ = (0.5, 40.0)
#: Evaluation record length of GB/T 5599-2019 [s] (notes section 1.4; Tongji 2023).
STANDARD_RECORD_S = 5.0
#: Grade limits for passenger cars / EMUs (notes section 1.5).
GRADE_LIMITS = (2.5, 2.75, 3.0)
GRADES: tuple[str, ...] = ("excellent", "good", "acceptable", "unacceptable")
INVALID_GRADE = "invalid"
#: Low-frequency gains of the B(f) weighting: vertical 0.588, lateral 0.737 (notes section 2).
B_GAIN = {"vertical": 0.588, "lateral": 0.737}


# --------------------------------------------------------------------------- weightings


def correction_factor(freq_hz, direction: str) -> np.ndarray:
    """Frequency-correction factor F(f) of GB/T 5599-2019 [-].

    Parameters
    ----------
    freq_hz : array_like
        Frequencies [Hz].
    direction : {"lateral", "vertical"}

    Returns
    -------
    numpy.ndarray

    Notes
    -----
    Notes section 1.3 (identical in four independent implementations):

    ==========  =====================  ==============
    direction   band                   F(f)
    ==========  =====================  ==============
    vertical    0.5 <= f < 5.9 Hz      0.325 f^2
                5.9 <= f < 20 Hz       400 / f^2
                f >= 20 Hz             1
    lateral     0.5 <= f < 5.4 Hz      0.8 f^2
                5.4 <= f < 26 Hz       650 / f^2
                f >= 26 Hz             1
    ==========  =====================  ==============

    Boundary choice (the standard's inequality is not confirmed): each breakpoint belongs to the
    upper branch, as the table is written.  F jumps by 1.6 % at 5.9 Hz and 4.5 % at 5.4 Hz, so
    the choice moves W by < 0.1 % (notes section 1.3).  Below 0.5 Hz the first branch is
    extended (used only by explicitly non-standard bands).
    """
    check_choice(direction, DIRECTIONS, "direction")
    f = np.asarray(freq_hz, dtype=float)
    if direction == "vertical":
        return np.where(f < 5.9, 0.325 * f**2, np.where(f < 20.0, 400.0 / np.maximum(f, 1e-300) ** 2, 1.0))
    return np.where(f < 5.4, 0.8 * f**2, np.where(f < 26.0, 650.0 / np.maximum(f, 1e-300) ** 2, 1.0))


def weighting_b(freq_hz, direction: str) -> np.ndarray:
    """Sperling/UIC-ORE comfort weighting B(f) of the integral (filter) form [-].

    Parameters
    ----------
    freq_hz : array_like
        Frequencies [Hz].
    direction : {"lateral", "vertical"}

    Returns
    -------
    numpy.ndarray

    Notes
    -----
    ``B_v(f) = 0.588 sqrt((1.911 f^2 + (0.25 f^2)^2) / ((1 - 0.277 f^2)^2 + (1.563 f - 0.0368 f^3)^2))``;
    lateral uses the gain 0.737 instead of 0.588 (notes section 2, ``janiex/SimulinkMatlab``
    ``Matlab/sperling.m``; ``comfpy`` uses 1.25 * 0.588 = 0.735, 0.3 % lower).
    """
    check_choice(direction, DIRECTIONS, "direction")
    f = np.asarray(freq_hz, dtype=float)
    num = 1.911 * f**2 + (0.25 * f**2) ** 2
    den = (1.0 - 0.277 * f**2) ** 2 + (1.563 * f - 0.0368 * f**3) ** 2
    return B_GAIN[direction] * np.sqrt(num / den)


# --------------------------------------------------------------------------- checks


def check_evaluation_band(band_hz, fs_hz: float) -> tuple[float, float, bool]:
    """Check that a sample rate supports a Sperling evaluation band, before any data is read.

    Parameters
    ----------
    band_hz : (float, float)
        Evaluation band [Hz]; the standard's is (0.5, 40).
    fs_hz : float
        Sample rate [Hz].

    Returns
    -------
    (float, float, bool)
        Low and high edge [Hz] and ``band_limited`` (True when not the standard band).

    Raises
    ------
    AnalysisError
        If ``fs_hz / 2`` is below the upper edge; the message says how to request an explicitly
        band-limited evaluation.
    ParameterError
        If the band is malformed.
    """
    return _check_band(band_hz, check_fs(fs_hz))


def _check_band(band_hz, fs_hz: float) -> tuple[float, float, bool]:
    """Validate a Sperling evaluation band; returns (lo, hi, band_limited)."""
    try:
        lo, hi = (float(v) for v in band_hz)
    except (TypeError, ValueError):
        raise ParameterError(f"band_hz={band_hz!r} must be a pair (low_hz, high_hz)") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
        raise ParameterError(f"band_hz={band_hz!r} must satisfy 0 < low_hz < high_hz")
    nyquist = fs_hz / 2.0
    if hi > nyquist:
        standard = (lo, hi) == STANDARD_BAND_HZ
        what = "the GB/T 5599-2019 evaluation band 0.5-40 Hz" if standard else f"the evaluation band {lo:g}-{hi:g} Hz"
        raise AnalysisError(
            f"fs_hz={fs_hz:g} gives a Nyquist frequency of {nyquist:g} Hz, below the {hi:g} Hz upper edge of "
            f"{what}; use a log sampled at >= {2 * hi:g} Hz, or ask for a band-limited (non-standard, flagged) "
            f"evaluation with band_hz=({lo:g}, {nyquist:g})"
        )
    return lo, hi, (lo, hi) != STANDARD_BAND_HZ


def _band_lines(n: int, fs: float, lo: float, hi: float):
    """Indices, frequencies and one-sided factors of the rfft lines in [lo, hi]."""
    freq = np.fft.rfftfreq(n, 1.0 / fs)
    idx = np.flatnonzero((freq >= lo * (1 - 1e-12)) & (freq <= hi * (1 + 1e-12)))
    if idx.size == 0:
        raise AnalysisError(
            f"a record of {n / fs:g} s (line spacing {fs / n:g} Hz) has no spectral line in {lo:g}-{hi:g} Hz; "
            f"use longer records (GB/T 5599-2019: 5 s) or a wider band"
        )
    c = np.full(idx.size, 2.0)
    c[idx == 0] = 1.0
    if n % 2 == 0:
        c[idx == n // 2] = 1.0
    return idx, freq[idx], c


# --------------------------------------------------------------------------- core


def sperling_of_records(records_2d, fs_hz: float, direction: str, method: str = "gbt5599",
                        band_hz=STANDARD_BAND_HZ, detrend: str = "constant") -> np.ndarray:
    """Sperling index of every row of a 2-D array of evaluation records, vectorised.

    Parameters
    ----------
    records_2d : array_like
        ``[n_records, n_samples]`` carbody acceleration [m/s^2], one record per row (GB/T 5599-2019:
        5 s records); a 1-D input is one record.
    fs_hz : float
        Sample rate [Hz]; must give a Nyquist frequency at or above the band's upper edge.
    direction : {"lateral", "vertical"}
        Selects F(f) (and B(f) for ``method="filter"``).
    method : {"gbt5599", "filter"}
        ``"gbt5599"``: the GB/T 5599-2019 discrete spectral-line sum (the compliance method).
        ``"filter"``: the UIC/ORE weighting-filter (rms, integral B(f)) form - a diagnostic,
        **not** the GB/T 5599-2019 compliance method; it gives different numbers for random vibration.
    band_hz : (float, float)
        Evaluation band [Hz], edges inclusive; the standard's is (0.5, 40).  Any other band is a
        non-standard, band-limited evaluation.
    detrend : {"constant", "linear", "none"}
        Removed from each record before the FFT (default: the mean).

    Returns
    -------
    numpy.ndarray
        W per record [-]; NaN for records containing NaN.

    Raises
    ------
    AnalysisError
        If ``fs_hz / 2`` is below the band's upper edge (the message says how to ask for a
        band-limited evaluation), or a record has no spectral line in the band.
    ParameterError
        For an unknown direction, method or detrend, or a malformed band.

    Notes
    -----
    **GB/T 5599-2019 (method "gbt5599")**, notes sections 1.2-1.3 and Annex E as implemented
    by the sources there::

        A_i = c_i |X_i| / N,   X = rfft(record - mean),   c_i = 2 (1 at the Nyquist line)
        W_i = 3.57 [(A_i^3 / f_i) F(f_i)]^(1/10)
        W   = (sum_i W_i^10)^(1/10) = 3.57 (sum_i A_i^3 F(f_i) / f_i)^(1/10),   0.5 <= f_i <= 40 Hz

    with A_i the single-sided peak amplitude [m/s^2] of spectral line i of the whole record.

    **Method "filter"** (UIC 513 / ORE integral form, notes section 2)::

        Wz = (integral a(f)^2 B(f)^2 df)^(1/6.67),  a in cm/s^2
           = (2e4 sum_i ms_i B(f_i)^2)^0.15 = 4.417 a_w,rms^0.3,   ms_i = c_i |X_i|^2 / N^2 [m^2/s^4]

    evaluated on the same record lines and band (so it is the rms of the B-weighted acceleration,
    realised in the frequency domain; a single sine gives ``(100 A B(f))^0.3``).

    **What the standard leaves open and what carsway chose** (notes sections 1.4, 7):

    * Window: *rectangular* on the whole record, no overlap between records.  A pure tone on a
      line gives the analytic W (notes 5.1); a Hann window with coherent-gain correction would
      raise it by 2.3 % (notes 1.6).  Off-line tones leak (1.1 Hz: -5 %), as in the vendor's
      rectangular FFT.  The record is not averaged from sub-spectra.
    * Record length: 5 s (:func:`sperling_records` default); W of the cubic sum falls as
      ``T^-0.05`` for broadband vibration, so other lengths are not comparable.
    * Band edges: lines at exactly 0.5 and 40 Hz are included.  F(f) breakpoints: see
      :func:`correction_factor`.
    * Detrending: the record mean is removed (gravity on a vertical channel, a quasi-static
      curving acceleration on a lateral one).  With the rectangular window this affects only the
      DC line, which is outside the band, so W does not depend on the offset.  No linear
      detrend by default (a drift leaks into the low lines; pass ``detrend="linear"`` to remove it).
    * No band-pass/anti-alias filter is applied: the band limits are applied to the spectral
      lines.  Aliasing above Nyquist is the logger's responsibility.
    """
    fs = check_fs(fs_hz)
    check_choice(direction, DIRECTIONS, "direction")
    check_choice(method, METHODS, "method")
    check_choice(detrend, DETRENDS, "detrend")
    lo, hi, _ = _check_band(band_hz, fs)
    rec = as_records(records_2d)
    n_rec, n = rec.shape
    idx, f, c = _band_lines(n, fs, lo, hi)
    if method == "gbt5599":
        # sum_i (c_i |X_i| / N)^3 F_i / f_i
        weight = c**3 * correction_factor(f, direction) / f / float(n) ** 3
        const, expo = SPERLING_CONSTANT, 0.1
    else:
        weight = 2e4 * c * weighting_b(f, direction) ** 2 / float(n) ** 2
        const, expo = 1.0, 0.15
    out = np.full(n_rec, np.nan)
    good = np.flatnonzero(np.isfinite(rec.sum(axis=-1)))  # a NaN/inf sample makes the row sum non-finite
    all_good = good.size == n_rec
    top = int(idx[-1]) + 1
    for sl in chunk_rows(good.size, n):
        rows = good[sl]
        block = rec[sl] if all_good else rec[rows]
        if detrend == "linear":
            block = detrend_rows(block, detrend)
        # "constant": removing the mean changes only the DC line, which is never in the band (low > 0),
        # so the records are transformed as they are (no copy).
        mag = np.abs(np.fft.rfft(block, axis=-1)[:, idx[0]:top])[:, idx - idx[0]]
        s = (mag * mag * mag) @ weight if method == "gbt5599" else (mag * mag) @ weight
        out[rows] = const * s**expo
    return out


def sperling_index(x, fs_hz: float, direction: str, method: str = "gbt5599",
                   band_hz=STANDARD_BAND_HZ, detrend: str = "constant") -> float:
    """Sperling index W of one record (the whole of ``x``).

    Parameters
    ----------
    x : array_like
        Carbody acceleration [m/s^2] of one evaluation record; GB/T 5599-2019 prescribes 5 s
        (W depends on the record length, see :func:`sperling_of_records`).
    fs_hz : float
        Sample rate [Hz].
    direction : {"lateral", "vertical"}
    method : {"gbt5599", "filter"}
        ``"filter"`` is the UIC/ORE weighting-filter form, not the GB compliance method.
    band_hz : (float, float)
        Evaluation band [Hz]; anything but (0.5, 40) is a non-standard band-limited evaluation.
    detrend : {"constant", "linear", "none"}

    Returns
    -------
    float
        W [-].

    Raises
    ------
    AnalysisError
        If ``x`` contains NaN, is too short for the band, or ``fs_hz`` cannot support the band.

    Notes
    -----
    Formula, sources and choices: :func:`sperling_of_records`.  For a run, use
    :func:`sperling_records` (5 s records, NaN records flagged).
    """
    xx = as_signal(x)
    n_bad = int((~np.isfinite(xx)).sum())
    if n_bad:
        raise AnalysisError(
            f"Sperling index of a record with {n_bad} NaN samples (gaps); evaluate gap-free records "
            f"(sperling_records marks records with gaps as not valid)"
        )
    return float(sperling_of_records(xx[None, :], fs_hz, direction, method, band_hz, detrend)[0])


# --------------------------------------------------------------------------- per-record results


@dataclass(frozen=True, eq=False)  # holds arrays: identity equality, no hash of arrays
class SperlingResult:
    """Sperling index per evaluation record of a run.

    Attributes
    ----------
    start_s : numpy.ndarray
        Record start times [s] (plus ``time_offset_s``); each record spans ``[start_s, start_s + record_s)``.
    value : numpy.ndarray
        W per record [-]; NaN where not valid.
    grade : numpy.ndarray
        :func:`sperling_grade` of each value (``"invalid"`` for NaN).
    valid : numpy.ndarray
        False for records containing NaN (gaps).
    method : str
        ``"gbt5599"`` or ``"filter"`` (UIC/ORE weighting-filter form, not the GB compliance method).
    record_s : float
        Record length [s] as realised in whole samples.
    direction : str
        ``"lateral"`` or ``"vertical"``.
    band_hz : (float, float)
        Evaluation band [Hz].
    band_limited : bool
        True if ``band_hz`` is not the standard 0.5-40 Hz (explicitly requested non-standard evaluation).
    fs_hz : float
        Sample rate [Hz].
    tail_s : float
        Duration [s] at the end of the signal not evaluated (shorter than one record).
    """

    start_s: np.ndarray
    value: np.ndarray
    grade: np.ndarray
    valid: np.ndarray
    method: str
    record_s: float
    direction: str
    band_hz: tuple[float, float] = STANDARD_BAND_HZ
    band_limited: bool = False
    fs_hz: float = float("nan")
    tail_s: float = 0.0

    @property
    def is_standard(self) -> bool:
        """True for the GB/T 5599-2019 procedure: method gbt5599, 5 s records, 0.5-40 Hz."""
        return self.method == "gbt5599" and not self.band_limited and abs(self.record_s - STANDARD_RECORD_S) < 1e-9

    def to_pandas(self) -> pd.DataFrame:
        """Columns ``start_s``, ``end_s``, ``value``, ``grade``, ``valid``; the settings in ``attrs``."""
        df = pd.DataFrame({
            "start_s": self.start_s, "end_s": self.start_s + self.record_s,
            "value": self.value, "grade": self.grade, "valid": self.valid,
        })
        df.attrs.update(method=self.method, record_s=self.record_s, direction=self.direction,
                        band_hz=self.band_hz, band_limited=self.band_limited, fs_hz=self.fs_hz,
                        tail_s=self.tail_s, is_standard=self.is_standard)
        return df


def sperling_records(x, fs_hz: float, direction: str, record_s: float = STANDARD_RECORD_S,
                     method: str = "gbt5599", band_hz=STANDARD_BAND_HZ, detrend: str = "constant",
                     time_offset_s: float = 0.0) -> SperlingResult:
    """Sperling index of each whole, non-overlapping record of a run.

    Parameters
    ----------
    x : array_like
        Carbody acceleration [m/s^2]; NaN marks gaps.
    fs_hz : float
        Sample rate [Hz].
    direction : {"lateral", "vertical"}
    record_s : float
        Record length [s] (rounded to whole samples); GB/T 5599-2019: 5 s.
    method : {"gbt5599", "filter"}
    band_hz : (float, float)
        Evaluation band [Hz]; non-standard bands are flagged ``band_limited``.
    detrend : {"constant", "linear", "none"}
    time_offset_s : float
        Recording-clock time of sample 0 [s], added to ``start_s``.

    Returns
    -------
    SperlingResult
        A record containing NaN gets NaN with ``valid`` False; the incomplete last record is not
        evaluated (its length is ``tail_s``).

    Raises
    ------
    AnalysisError
        As :func:`sperling_of_records`, or if ``x`` is shorter than one record.

    Notes
    -----
    Records are consecutive and do not overlap (one value per 5 s), a carsway choice; the
    standard's overlap is not confirmed (notes section 1.4).  Formula and choices:
    :func:`sperling_of_records`.
    """
    fs = check_fs(fs_hz)
    xx = as_signal(x)
    n = seconds_to_samples(record_s, fs, "record_s")
    lo, hi, limited = _check_band(band_hz, fs)
    n_rec = xx.size // n
    if n_rec == 0:
        raise AnalysisError(f"signal of {xx.size / fs:g} s is shorter than one {n / fs:g} s Sperling record")
    rec = xx[: n_rec * n].reshape(n_rec, n)
    value = sperling_of_records(rec, fs, direction, method, (lo, hi), detrend)
    return SperlingResult(
        start_s=np.arange(n_rec) * (n / fs) + float(time_offset_s), value=value,
        grade=sperling_grade(value), valid=np.isfinite(value), method=method, record_s=n / fs,
        direction=direction, band_hz=(lo, hi), band_limited=limited, fs_hz=fs,
        tail_s=(xx.size - n_rec * n) / fs,
    )


# --------------------------------------------------------------------------- grading and statistics


def sperling_grade(value):
    """Passenger-car / EMU grade of a Sperling value (GB/T 5599-2019, notes section 1.5).

    Parameters
    ----------
    value : float or array_like
        W [-].

    Returns
    -------
    str or numpy.ndarray of str
        ``"excellent"`` (W < 2.5), ``"good"`` (2.5 <= W < 2.75), ``"acceptable"``
        (2.75 <= W <= 3.0), ``"unacceptable"`` (W > 3.0); ``"invalid"`` for NaN.

    Notes
    -----
    The standard's inclusiveness is not confirmed (notes section 7.2).  carsway's choice: a
    value at a lower limit belongs to the worse grade (2.5 is "good", 2.75 "acceptable"),
    except that the pass limit 3.0 itself still passes ("acceptable"), reading the table's
    "2.75-3.00" as a closed interval.  The same limits are applied to ``method="filter"``
    values for orientation only; they are GB/T 5599 limits for the GB method.
    """
    v = np.asarray(value, dtype=float)
    g1, g2, g3 = GRADE_LIMITS
    out = np.select(
        [np.isnan(v), v < g1, v < g2, v <= g3],
        [INVALID_GRADE, GRADES[0], GRADES[1], GRADES[2]],
        default=GRADES[3],
    )
    return str(out) if v.ndim == 0 else out


def section_statistics(values) -> dict:
    """Statistics of the per-record Sperling values of one section (or speed class).

    Parameters
    ----------
    values : array_like
        W per record; NaN (not valid) records are left out and counted.

    Returns
    -------
    dict
        ``n`` (valid records), ``n_invalid``, ``mean``, ``median``, ``p95`` (linear-interpolated
        95th percentile), ``max``, ``share_above_2_5`` (share of valid records with W >= 2.5, i.e.
        not "excellent", consistent with :func:`sperling_grade`).  With no valid record ``n`` is 0
        and the statistics are NaN.

    Notes
    -----
    GB/T 5599-2019 Annex D prescribes the per-section statistic; its text was not available
    (notes section 1.4).  The implementations found report the maximum of the 5 s values; carsway
    reports the maximum together with the distribution.
    """
    v = np.asarray(values, dtype=float).ravel()
    ok = v[np.isfinite(v)]
    stats = {"n": int(ok.size), "n_invalid": int(v.size - ok.size)}
    if ok.size == 0:
        stats.update(mean=np.nan, median=np.nan, p95=np.nan, max=np.nan, share_above_2_5=np.nan)
        return stats
    stats.update(
        mean=float(ok.mean()), median=float(np.median(ok)), p95=float(np.percentile(ok, 95)),
        max=float(ok.max()), share_above_2_5=float(np.mean(ok >= GRADE_LIMITS[0])),
    )
    return stats
