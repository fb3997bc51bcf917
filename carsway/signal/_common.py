"""Shared argument checks, option names and small array helpers of the signal chain.

Errors follow one rule: an invalid *option* (unknown direction, overlap of 1.2,
a band with its edges swapped) is a :class:`~carsway.errors.ParameterError`;
a refusal caused by the *data* (sample rate too low for the band, a record too
short, nothing left after skipping NaN) is an :class:`~carsway.errors.AnalysisError`.
Both are ``ValueError`` subclasses.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Literal

import numpy as np

from carsway.errors import AnalysisError, ParameterError

#: Direction of a carbody acceleration for the ride indices.
Direction = Literal["lateral", "vertical"]
DIRECTIONS: tuple[str, ...] = ("lateral", "vertical")

#: Spectral windows accepted by name (scipy.signal.get_window names; "rectangular" = "boxcar").
WindowName = Literal["hann", "hamming", "blackman", "blackmanharris", "flattop", "boxcar", "rectangular"]
WINDOWS: tuple[str, ...] = ("hann", "hamming", "blackman", "blackmanharris", "flattop", "boxcar", "rectangular")

#: Detrending applied per record or segment before a transform.
Detrend = Literal["constant", "linear", "none"]
DETRENDS: tuple[str, ...] = ("constant", "linear", "none")


def check_choice(value: str, allowed: tuple[str, ...], name: str) -> str:
    """Return ``value`` if it is one of ``allowed``, else raise ParameterError."""
    if value not in allowed:
        raise ParameterError(f"{name}={value!r} is not supported; supported are {', '.join(allowed)}")
    return value


def check_fs(fs_hz: float) -> float:
    """Return a positive finite sample rate [Hz] or raise ParameterError."""
    fs = float(fs_hz)
    if not np.isfinite(fs) or fs <= 0:
        raise ParameterError(f"fs_hz={fs_hz!r} must be a positive finite sample rate in Hz")
    return fs


def as_signal(x, name: str = "x") -> np.ndarray:
    """Return ``x`` as a 1-D float64 array (no copy when it already is one)."""
    arr = np.asarray(x, dtype=float)
    if arr.ndim != 1:
        raise ParameterError(f"{name} must be a 1-D array of samples, got shape {arr.shape}")
    return arr


def as_records(records_2d, name: str = "records_2d") -> np.ndarray:
    """Return a 2-D float64 array (one record per row); a 1-D input is one record."""
    arr = np.asarray(records_2d, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2:
        raise ParameterError(f"{name} must be 2-D (records x samples), got shape {arr.shape}")
    return arr


def check_band(band_hz, fs_hz: float, name: str = "band_hz", allow_zero: bool = False) -> tuple[float, float]:
    """Validate a frequency band ``(low, high)`` [Hz] against the Nyquist frequency.

    Raises ParameterError for a malformed band and AnalysisError when the upper
    edge lies above the Nyquist frequency ``fs_hz / 2`` (the data cannot support it).
    """
    try:
        lo, hi = (float(v) for v in band_hz)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}={band_hz!r} must be a pair (low_hz, high_hz)") from None
    if not (np.isfinite(lo) and np.isfinite(hi)) or hi <= lo or lo < 0 or (lo == 0 and not allow_zero):
        raise ParameterError(f"{name}={band_hz!r} must satisfy 0 < low_hz < high_hz")
    nyquist = fs_hz / 2.0
    if hi > nyquist:
        raise AnalysisError(
            f"{name} upper edge {hi:g} Hz is above the Nyquist frequency {nyquist:g} Hz of fs_hz={fs_hz:g}; "
            f"record at a higher sample rate or lower the band's upper edge"
        )
    return lo, hi


def seconds_to_samples(duration_s: float, fs_hz: float, name: str) -> int:
    """Round a duration [s] to a whole number (>= 1) of samples."""
    d = float(duration_s)
    if not np.isfinite(d) or d <= 0:
        raise ParameterError(f"{name}={duration_s!r} must be a positive duration in seconds")
    n = int(round(d * fs_hz))
    if n < 1:
        raise AnalysisError(f"{name}={d:g} s is shorter than one sample at fs_hz={fs_hz:g}")
    return n


#: General cosine window coefficients ``a_k`` of ``w[n] = sum_k (-1)^k a_k cos(2 pi k n / N)``, the
#: values of ``scipy.signal.windows`` (Harris, "On the use of windows for harmonic analysis with the
#: discrete Fourier transform", Proc. IEEE 66 (1978); flat top: D'Antona & Ferrero 2006, as scipy).
_COSINE_WINDOWS: dict[str, tuple[float, ...]] = {
    "hann": (0.5, 0.5),
    "hamming": (0.54, 0.46),
    "blackman": (0.42, 0.50, 0.08),
    "blackmanharris": (0.35875, 0.48829, 0.14128, 0.01168),
    "flattop": (0.21557895, 0.41663158, 0.277263158, 0.083578947, 0.006947368),
    "boxcar": (1.0,),
    "rectangular": (1.0,),
}


@lru_cache(maxsize=64)
def _window_cached(name: str, n: int) -> np.ndarray:
    # periodic: the symmetric window of n + 1 points without its last one (scipy's fftbins=True);
    # NumPy here rather than scipy.signal.get_window, whose import costs 0.8 s (equal to 1e-15: tests)
    phase = 2.0 * np.pi * np.arange(n) / n
    w = np.zeros(n)
    for k, a in enumerate(_COSINE_WINDOWS[name]):
        w += (-1) ** k * a * np.cos(k * phase)
    if n == 1:  # scipy's convention for a one-point window
        w = np.ones(1)
    w.setflags(write=False)
    return w


def get_window(name: str, n: int) -> np.ndarray:
    """Periodic (DFT-even) window of ``n`` samples, read-only and cached."""
    check_choice(name, WINDOWS, "window")
    return _window_cached(name, int(n))


def detrend_rows(records: np.ndarray, detrend: str) -> np.ndarray:
    """Remove the mean (``"constant"``) or least-squares line (``"linear"``) of each row.

    Always returns a new array (the input may be a read-only strided view).
    """
    check_choice(detrend, DETRENDS, "detrend")
    if detrend == "none":
        return np.array(records, dtype=float)
    out = records - records.mean(axis=-1, keepdims=True)
    if detrend == "linear":
        n = records.shape[-1]
        t = np.arange(n, dtype=float) - (n - 1) / 2.0
        denom = float(t @ t)
        if denom > 0:
            slope = (out @ t) / denom
            out -= slope[..., None] * t
    return out


def nan_rows(records: np.ndarray) -> np.ndarray:
    """Boolean mask of rows that contain any non-finite sample."""
    return ~np.isfinite(records).all(axis=-1)


def finite_runs(mask: np.ndarray) -> np.ndarray:
    """``(start, stop)`` index pairs (stop exclusive) of the runs of True in a 1-D mask."""
    m = np.concatenate(([False], np.asarray(mask, dtype=bool), [False]))
    edges = np.flatnonzero(m[1:] != m[:-1])
    return edges.reshape(-1, 2)


def windows_with_nan(x: np.ndarray, starts: np.ndarray, length: int) -> np.ndarray:
    """For windows ``x[s:s+length]`` return True where the window touches a non-finite sample."""
    nonfinite = ~np.isfinite(x)
    if not nonfinite.any():  # the common case; skips a cumulative sum over the whole log
        return np.zeros(np.shape(starts), dtype=bool)
    bad = np.concatenate(([0], np.cumsum(nonfinite, dtype=np.int64)))
    return (bad[starts + length] - bad[starts]) > 0


def chunk_rows(n_rows: int, row_len: int, budget_values: int = 1 << 22):
    """Yield ``slice`` objects splitting ``n_rows`` rows into chunks of about ``budget_values`` samples."""
    step = max(1, budget_values // max(1, row_len))
    for start in range(0, n_rows, step):
        yield slice(start, min(n_rows, start + step))
