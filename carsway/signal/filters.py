"""Filters of the analysis chain: zero-phase Butterworth band-pass and the decimation low-pass.

One band-pass (:func:`bandpass_zero_phase`), shared by the criteria and the episode detector, and
one anti-aliasing low-pass (:func:`kaiser_lowpass`) for the decimated copy of every channel, so no
module carries its own filter code.

Both are applied with NumPy FFTs and need no ``scipy.signal`` at run time: importing
``scipy.signal`` costs 0.8 s (it pulls ``scipy.stats``, ``scipy.interpolate`` and
``scipy.optimize``), which was a third of ``carsway analyze`` on a one-hour log.  The tests check
both against ``scipy.signal`` (``butter``/``sosfiltfilt``, ``firwin``/``kaiserord``).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from carsway.errors import AnalysisError, ParameterError
from carsway.signal._common import as_signal, check_band, check_fs, finite_runs

#: Default Butterworth design order.  Applied forward and backward the magnitude response is
#: squared, i.e. an effective 8th-order roll-off with zero phase.
DEFAULT_ORDER = 4


def _check_bandpass(band_hz, fs_hz: float, order: int) -> tuple[float, float, float]:
    fs = check_fs(fs_hz)
    lo, hi = check_band(band_hz, fs)
    if hi >= fs / 2.0:
        raise AnalysisError(
            f"band-pass upper edge {hi:g} Hz must be below the Nyquist frequency {fs / 2.0:g} Hz "
            f"of fs_hz={fs:g}; lower the band's upper edge or record at a higher sample rate"
        )
    if int(order) != order or order < 1:
        raise ParameterError(f"order={order!r} must be a positive integer")
    return fs, lo, hi


def butter_bandpass_gain(f_hz, band_hz, fs_hz: float, order: int = DEFAULT_ORDER) -> np.ndarray:
    """Squared magnitude ``|H|^2`` of the digital Butterworth band-pass at the frequencies ``f_hz``.

    Parameters
    ----------
    f_hz : array_like
        Frequencies [Hz], ``0 <= f <= fs/2``.
    band_hz : (float, float)
        Lower and upper -3 dB edges [Hz] of the design (of one pass).
    fs_hz : float
        Sample rate [Hz].
    order : int
        Order of the low-pass prototype (the band-pass has ``2 * order`` poles).

    Returns
    -------
    numpy.ndarray
        ``|H(e^{j 2 pi f / fs})|^2``, which is also the (real, zero-phase) response of the filter
        applied forward and backward.

    Notes
    -----
    The design of ``scipy.signal.butter(order, band_hz, "bandpass", fs=fs_hz)``: the analogue
    prototype ``|H_lp(j W)|^2 = 1 / (1 + W^(2 order))`` (Oppenheim & Schafer, Discrete-Time Signal
    Processing, 3rd ed., sec. 7.2.1), the low-pass to band-pass substitution
    ``W = (w^2 - w0^2) / (w B)`` with ``w0^2 = w_lo w_hi`` and ``B = w_hi - w_lo``, and the bilinear
    transform with pre-warped edges, ``w = 2 fs tan(pi f / fs)`` (ibid., sec. 7.1.2).  The test
    suite checks it against ``scipy.signal.sosfreqz`` of that design.
    """
    fs, lo, hi = _check_bandpass(band_hz, fs_hz, order)
    return _gain(np.asarray(f_hz, dtype=float), lo, hi, fs, int(order))


def _gain(f: np.ndarray, lo: float, hi: float, fs: float, order: int) -> np.ndarray:
    """:func:`butter_bandpass_gain` without the checks (the band already validated)."""
    w = 2.0 * fs * np.tan(np.pi * np.clip(f, 0.0, 0.5 * fs) / fs)
    w_lo, w_hi = 2.0 * fs * np.tan(np.pi * lo / fs), 2.0 * fs * np.tan(np.pi * hi / fs)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        x = (w * w - w_lo * w_hi) / (w * (w_hi - w_lo))
        g = 1.0 / (1.0 + x ** (2 * order))
    return np.where(np.isfinite(x), g, 0.0)  # 0 Hz and fs/2 are stopband


def fast_fft_length(n: int) -> int:
    """Smallest 5-smooth integer (``2^a 3^b 5^c``) >= ``n``, a fast FFT length for pocketfft."""
    n = int(n)
    if n <= 6:
        return max(1, n)
    best = 1 << (n - 1).bit_length()
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            # smallest power of two that brings p35 to >= n
            m = p35 << max(0, (-(-n // p35) - 1).bit_length())
            best = min(best, m)
            p35 *= 3
        p5 *= 5
    return best


def _pad_length(lo_hz: float, fs: float) -> int:
    # ~3 periods of the lower edge: the ends of a run settle to ~1e-3 of a step there (and the
    # outer half of the padding is tapered, so the transient starts smaller still)
    return int(np.ceil(3.0 * fs / lo_hz))


def _zero_phase_run(x: np.ndarray, fs: float, band: tuple[float, float], order: int, pad: int) -> np.ndarray:
    """Filter one gap-free run: odd extension over ``pad`` samples, tapered, then ``|H|^2`` by FFT."""
    n = x.size
    p = min(pad, n - 1)
    if p > 0:
        left = 2.0 * x[0] - x[p:0:-1]
        right = 2.0 * x[-1] - x[-2:-p - 2:-1]
        xp = np.concatenate((left, x, right))
    else:
        xp = x.astype(float, copy=True)
    xp -= xp.mean()  # the band-pass removes the mean anyway; the taper below should not see it
    h = p // 2
    if h > 1:
        ramp = 0.5 - 0.5 * np.cos(np.pi * np.arange(h) / h)
        xp[:h] *= ramp
        xp[-h:] *= ramp[::-1]
    nfft = fast_fft_length(xp.size + p)  # p zeros after the run: no wrap-around into the data
    g = _gain(np.fft.rfftfreq(nfft, 1.0 / fs), band[0], band[1], fs, order)
    y = np.fft.irfft(np.fft.rfft(xp, nfft) * g, nfft)
    return y[p:p + n]


def bandpass_zero_phase(x, fs_hz: float, band_hz, order: int = DEFAULT_ORDER) -> np.ndarray:
    """Zero-phase Butterworth band-pass (forward-backward response ``|H|^2``) applied gap by gap.

    Parameters
    ----------
    x : array_like
        Samples [any unit]; NaN marks samples that were not recorded.
    fs_hz : float
        Sample rate [Hz].
    band_hz : (float, float)
        Pass band [Hz] (-3 dB edges of the one-pass design, see :func:`butter_bandpass_gain`).
    order : int
        Design order.

    Returns
    -------
    numpy.ndarray
        Filtered samples, same length.  NaN stays NaN.  Each finite run between gaps is
        filtered on its own (a filter must not ring across a gap); a run of at most
        ``3 * (2 * order + 1)`` samples is returned as NaN, i.e. not evaluated.

    Raises
    ------
    AnalysisError
        If the upper edge is at or above the Nyquist frequency.
    ParameterError
        If the band or order is malformed.

    Notes
    -----
    The response is that of ``scipy.signal.sosfiltfilt`` with the Butterworth design (the squared
    magnitude, zero phase; the -3 dB design edges become -6 dB edges of the applied filter),
    applied as a product in the frequency domain (one FFT pair per run).  The ends differ from
    ``sosfiltfilt``'s: each run is extended by odd reflection over three periods of the lower band
    edge (as ``sosfiltfilt(padtype="odd")`` with that pad length), the outer half of that extension
    tapered to zero and followed by zeros, so edge transients stay at the per-mille level; in the
    interior (more than the pad length from an end) the two agree to better than 1e-6 of the signal
    (tests).  Callers that need clean data exclude windows near gaps.
    """
    x = as_signal(x)
    fs, lo, hi = _check_bandpass(band_hz, fs_hz, order)
    pad = _pad_length(lo, fs)
    min_len = 3 * (2 * int(order) + 1)
    finite = np.isfinite(x)
    if finite.all():
        if x.size <= min_len:
            return np.full(x.shape, np.nan)
        return _zero_phase_run(x, fs, (lo, hi), int(order), pad)
    out = np.full_like(x, np.nan)
    for start, stop in finite_runs(finite):
        if stop - start > min_len:
            out[start:stop] = _zero_phase_run(x[start:stop], fs, (lo, hi), int(order), pad)
    return out


@lru_cache(maxsize=32)
def _kaiser_taps(q: int, attenuation_db: float) -> np.ndarray:
    # Kaiser's formulas (Oppenheim & Schafer, 3rd ed., eqs. 7.62-7.63): beta for the attenuation,
    # length for the transition width; transition 0.4 .. 0.6 of the output rate
    width = 2.0 * np.pi * 0.2 / q  # rad/sample
    a = float(attenuation_db)
    beta = 0.1102 * (a - 8.7) if a > 50 else (0.5842 * (a - 21) ** 0.4 + 0.07886 * (a - 21) if a >= 21 else 0.0)
    n = int(np.ceil((a - 7.95) / (2.285 * width))) + 1
    n += 1 - n % 2  # odd: a whole-sample delay of (n - 1) / 2
    m = np.arange(n) - (n - 1) / 2.0
    fc = 0.5 / q  # cut-off at half the output rate (cycles/sample), the middle of the transition
    taps = 2.0 * fc * np.sinc(2.0 * fc * m) * np.kaiser(n, beta)
    taps /= taps.sum()  # unit gain at 0 Hz
    taps.setflags(write=False)
    return taps


def kaiser_lowpass(q: int, attenuation_db: float = 60.0) -> np.ndarray:
    """Linear-phase FIR anti-aliasing low-pass for decimation by ``q`` (windowed sinc, Kaiser window).

    Pass band to 0.4 of the output rate ``fs / q`` (ripple ``10^(-A/20)``, 0.009 dB for 60 dB),
    stop band from 0.6 of it (attenuation ``A``): what folds back from above the output Nyquist
    frequency lands above 0.4 of the output rate, outside the pass band.

    Parameters
    ----------
    q : int
        Decimation factor (>= 2).
    attenuation_db : float
        Stop-band attenuation [dB].

    Returns
    -------
    numpy.ndarray
        Odd number of taps (365 for ``q = 20`` and 60 dB), unit sum, read-only.

    Notes
    -----
    Window method with Kaiser's design formulas (Oppenheim & Schafer, Discrete-Time Signal
    Processing, 3rd ed., sec. 7.5.3); the same filter as ``scipy.signal.firwin(n, 0.5 / q * 2,
    window=("kaiser", beta))`` (tests).
    """
    if int(q) != q or q < 2:
        raise ParameterError(f"q={q!r} must be an integer >= 2")
    return _kaiser_taps(int(q), float(attenuation_db))
