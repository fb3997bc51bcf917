"""Dominant frequency in a band and its prominence (``band_power`` lives in spectra, re-exported here).

"Is there a clear swaying peak, and where?" - the question behind Fig. 1d and 15b of the
carbody-swaying study (an obvious 0.87 Hz peak on the original vehicle, no obvious dominant
frequency on the optimized one).  One vectorised core works on rows (evaluation records);
the single-signal functions call it with one row, so both always agree.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pandas as pd

from carsway.errors import AnalysisError, ParameterError
from carsway.signal._common import (
    as_records,
    as_signal,
    check_band,
    check_fs,
    chunk_rows,
    get_window,
)
from carsway.signal.spectra import PsdResult, band_power  # noqa: F401  (band_power re-exported)

#: Default swaying band [Hz] (glossary: "swaying episode"; the study's swaying is at 0.87-1 Hz).
SWAY_BAND_HZ = (0.5, 3.0)
#: Peak-to-median power ratio at and above which a peak is called "clear" (see :func:`dominant_frequency`).
CLEAR_PROMINENCE = 20.0
#: Default zero-padding factor: with a Hann window the log-parabola estimate is then biased by
#: < 0.002 bin in frequency and < 0.2 % in amplitude (measured in tests/signal/test_dominant.py).
DEFAULT_ZERO_PAD = 2


@dataclass(frozen=True)
class DominantFrequency:
    """The strongest spectral peak in a band.

    Attributes
    ----------
    freq_hz : float
        Interpolated peak frequency [Hz] (NaN if not evaluated).
    amplitude_mps2 : float
        Interpolated peak amplitude [m/s^2] (peak amplitude of an equivalent sine).
    prominence : float
        Peak power over the median power of the natural bins in the band [-].
    resolution_hz : float
        Natural bin spacing ``1 / T`` of the analysed interval [Hz] (the interpolated
        estimate is much finer than this, but two tones closer than ~2 bins are not resolved).
    is_clear : bool
        ``prominence >= clear_threshold``.
    band_hz : (float, float)
        Band searched [Hz].
    """

    freq_hz: float
    amplitude_mps2: float
    prominence: float
    resolution_hz: float
    is_clear: bool
    band_hz: tuple[float, float]

    def to_pandas(self) -> pd.DataFrame:
        """One-row table of the fields."""
        d = dict(self.__dict__)
        lo, hi = d.pop("band_hz")
        return pd.DataFrame([{**d, "band_low_hz": lo, "band_high_hz": hi}])


def _peak_from_power(power: np.ndarray, freq: np.ndarray, in_band: np.ndarray, natural: np.ndarray):
    """Vectorised peak search + log-parabola interpolation on rows of a power spectrum.

    ``power``: rows x bins (|amplitude|^2 or PSD); ``in_band``: bins searched; ``natural``: bins
    at the natural resolution used for the median.  Returns (freq, peak_power, prominence).
    """
    idx_band = np.flatnonzero(in_band)
    sub = power[:, idx_band]
    k = idx_band[np.argmax(sub, axis=1)]
    rows = np.arange(power.shape[0])
    # Neighbours; at an array edge mirror so the vertex stays on the bin.
    km = np.maximum(k - 1, 0)
    kp = np.minimum(k + 1, power.shape[1] - 1)
    tiny = np.finfo(float).tiny
    a = np.log(np.maximum(power[rows, km], tiny))
    b = np.log(np.maximum(power[rows, k], tiny))
    c = np.log(np.maximum(power[rows, kp], tiny))
    denom = a - 2.0 * b + c
    with np.errstate(invalid="ignore", divide="ignore"):
        delta = np.where(denom < 0, 0.5 * (a - c) / denom, 0.0)
    delta = np.clip(delta, -0.5, 0.5)
    log_peak = b - 0.25 * (a - c) * delta
    df = freq[1] - freq[0]
    f_peak = freq[k] + delta * df
    peak_power = np.exp(log_peak)
    median = np.median(power[:, natural], axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        prominence = np.where(median > 0, peak_power / median, np.where(peak_power > 0, np.inf, np.nan))
    return f_peak, peak_power, prominence


def _check_zero_pad(zero_pad) -> int:
    if int(zero_pad) != zero_pad or zero_pad < 1:
        raise ParameterError(f"zero_pad={zero_pad!r} must be a positive integer")
    return int(zero_pad)


def dominant_frequency_records(records_2d, fs_hz: float, band_hz=SWAY_BAND_HZ, window: str = "hann",
                               zero_pad: int = DEFAULT_ZERO_PAD,
                               clear_threshold: float = CLEAR_PROMINENCE) -> dict[str, np.ndarray]:
    """Dominant frequency of every row of a 2-D array of records, vectorised.

    Parameters
    ----------
    records_2d : array_like
        ``[n_records, n_samples]`` acceleration [m/s^2]; a 1-D input is one record.
    fs_hz : float
        Sample rate [Hz].
    band_hz : (float, float)
        Band searched [Hz], edges inclusive.
    window : str
        Window name, default Hann.
    zero_pad : int
        FFT length is ``zero_pad * n_samples`` (interpolation grid, not resolution).
    clear_threshold : float
        Prominence at and above which ``is_clear`` is True.

    Returns
    -------
    dict of numpy.ndarray
        ``freq_hz``, ``amplitude_mps2``, ``prominence``, ``is_clear`` (one value per row);
        rows containing NaN give NaN (``is_clear`` False).

    Raises
    ------
    AnalysisError
        If the band holds fewer than 3 natural bins of the record length (record too short
        for the band) or lies above the Nyquist frequency.

    Notes
    -----
    See :func:`dominant_frequency` for the method.
    """
    fs = check_fs(fs_hz)
    rec = as_records(records_2d)
    lo, hi = check_band(band_hz, fs)
    pad = _check_zero_pad(zero_pad)
    n_rec, n = rec.shape
    n_natural_band = int(np.floor(hi * n / fs) - np.ceil(lo * n / fs)) + 1
    if n_natural_band < 3:
        raise AnalysisError(
            f"a record of {n / fs:g} s has only {max(n_natural_band, 0)} frequency bins in "
            f"{lo:g}-{hi:g} Hz (resolution {fs / n:g} Hz); use records of at least {3 / (hi - lo):.3g} s"
        )
    n_fft = pad * n
    # Grid points j * fs / n_fft from one below the band to one above it (the interpolation neighbours).
    j0 = max(int(np.ceil(lo * n_fft / fs - 1e-9)) - 1, 0)
    j1 = min(int(np.floor(hi * n_fft / fs + 1e-9)) + 1, n_fft // 2)
    j = np.arange(j0, j1 + 1)
    freq = j * (fs / n_fft)
    in_band = (freq >= lo * (1 - 1e-12)) & (freq <= hi * (1 + 1e-12))
    natural = np.flatnonzero(in_band & (j % pad == 0))
    w = get_window(window, n)
    gain2 = (2.0 / w.sum()) ** 2  # peak-amplitude scaling, squared
    out = {k: np.full(n_rec, np.nan) for k in ("freq_hz", "amplitude_mps2", "prominence")}
    sums = rec.sum(axis=-1)
    good = np.flatnonzero(np.isfinite(sums))
    use_matmul = j.size <= _DFT_MAX_BINS and n * 2 * j.size <= _DFT_MAX_VALUES and good.size >= _DFT_MIN_ROWS
    all_good = good.size == n_rec
    # The DFT path needs no per-row temporaries of record length, so it takes all rows at once.
    for sl in chunk_rows(good.size, 2 * j.size if use_matmul else n_fft):
        rows = good[sl]
        block = rec[sl] if all_good else rec[rows]  # a view when no row is dropped
        mean = sums[rows] / n
        if use_matmul:
            power = _band_power_dft(block, mean, window, n, n_fft, j0, j1) * gain2
        else:
            spec = np.fft.rfft((block - mean[:, None]) * w, n=n_fft, axis=-1)[:, j0:j1 + 1]
            power = (spec.real**2 + spec.imag**2) * gain2
        f_pk, p_pk, prom = _peak_from_power(power, freq, in_band, natural)
        out["freq_hz"][rows] = f_pk
        out["amplitude_mps2"][rows] = np.sqrt(p_pk)
        out["prominence"][rows] = prom
    out["is_clear"] = np.where(np.isnan(out["prominence"]), False, out["prominence"] >= clear_threshold)
    return out


#: The band's spectrum is evaluated as a direct DFT (one matrix product, no copy of the records)
#: when it has at most this many grid points, the DFT matrix at most this many values, and there are
#: enough records to repay building the (cached) matrix; else by FFT.
_DFT_MAX_BINS = 256
_DFT_MAX_VALUES = 1 << 22
_DFT_MIN_ROWS = 32


@lru_cache(maxsize=8)
def _dft_matrix(window: str, n: int, n_fft: int, j0: int, j1: int):
    """Windowed cosine/sine DFT matrix ``[n, 2J]`` for grid points j0..j1 of an n_fft-point DFT, and its column sums."""
    k = np.arange(n)[:, None]
    phase = 2.0 * np.pi * ((k * np.arange(j0, j1 + 1)[None, :]) % n_fft) / n_fft
    w = get_window(window, n)[:, None]
    mat = np.hstack((w * np.cos(phase), -w * np.sin(phase)))
    mat.setflags(write=False)
    col = mat.sum(axis=0)
    col.setflags(write=False)
    return mat, col


def _band_power_dft(block: np.ndarray, mean: np.ndarray, window: str, n: int, n_fft: int, j0: int, j1: int):
    """|DFT|^2 of the mean-removed, windowed rows at grid points j0..j1, by one matrix product.

    The mean is removed algebraically (``X(x - m) = X(x) - m X(1)``), so the records are not copied.
    """
    mat, col = _dft_matrix(window, n, n_fft, j0, j1)
    y = block @ mat
    y -= mean[:, None] * col[None, :]
    n_j = j1 - j0 + 1
    return y[:, :n_j] ** 2 + y[:, n_j:] ** 2


def dominant_frequency(x, fs_hz: float, band_hz=SWAY_BAND_HZ, window: str = "hann",
                       zero_pad: int = DEFAULT_ZERO_PAD,
                       clear_threshold: float = CLEAR_PROMINENCE) -> DominantFrequency:
    """Dominant frequency in a band, interpolated between bins, with a prominence measure.

    Parameters
    ----------
    x : array_like
        Acceleration [m/s^2] of one gap-free interval (its mean is removed).
    fs_hz : float
        Sample rate [Hz].
    band_hz : (float, float)
        Band searched [Hz], edges inclusive; default 0.5-3 Hz (carbody swaying).
    window : str
        Window name, default Hann.
    zero_pad : int
        FFT length ``zero_pad * len(x)``; the default 2 makes the interpolation bias negligible.
    clear_threshold : float
        Prominence threshold of a "clear" peak, default 20 (13 dB).

    Returns
    -------
    DominantFrequency

    Raises
    ------
    AnalysisError
        If ``x`` contains NaN (use :func:`dominant_frequency_psd` on a :func:`welch_psd` for a
        log with gaps) or is too short for the band.

    Notes
    -----
    *Peak.*  ``P_k = |A_k|^2`` of the Hann-windowed, zero-padded, coherent-gain-corrected
    spectrum; the largest ``P_k`` with ``f_k`` in the band, refined by a parabola through the
    logarithms of the three bins around it ("Gaussian interpolation"):
    ``delta = (ln P_{k-1} - ln P_{k+1}) / (2 (ln P_{k-1} - 2 ln P_k + ln P_{k+1}))``,
    ``f = f_k + delta * df``, ``ln P = ln P_k - (ln P_{k-1} - ln P_{k+1}) delta / 4``.
    Gasior, M. and Gonzalez, J. L. (2004), "Improving FFT frequency measurement resolution by
    parabolic and Gaussian spectrum interpolation", AIP Conf. Proc. 732:276-285,
    DOI 10.1063/1.1831158; Smith, J. O., *Spectral Audio Signal Processing* (2011), "Quadratic
    interpolation of spectral peaks".  The amplitude is ``sqrt`` of the interpolated power, i.e.
    the scalloping loss is corrected.

    *Prominence* = interpolated peak power / median of ``P_k`` over the natural
    (non-interpolated) bins in the band.  For Gaussian white noise each bin's power is
    exponentially distributed, so ``P(prominence > t)`` is about ``M * 2**-t`` for ``M``
    bins: the default threshold 20 gives a false "clear" call with probability about
    ``M * 1e-6`` (about 1e-4 for a 60 s record in 0.5-3 Hz), while a steady sine grows in
    prominence with record length (coherent gain ``~ N`` against noise power ``~ N``).
    The threshold is a carsway choice; no standard defines a "clear" peak.  A lightly damped
    passive resonance excited by track irregularity can also be "clear"; a limit cycle is
    typically far above the threshold (hundreds).  The vendor practice quoted in
    ride-comfort-standards.md section 4.3 instead compares the peak bin with +-0.1 Hz neighbours.
    """
    xx = as_signal(x)
    n_bad = int((~np.isfinite(xx)).sum())
    if n_bad:
        raise AnalysisError(
            f"dominant frequency of an interval with {n_bad} NaN samples (gaps); choose a gap-free "
            f"interval, or use dominant_frequency_psd(welch_psd(...)) which skips segments with gaps"
        )
    fs = check_fs(fs_hz)
    res = dominant_frequency_records(xx[None, :], fs, band_hz, window, zero_pad, clear_threshold)
    lo, hi = check_band(band_hz, fs)
    return DominantFrequency(
        freq_hz=float(res["freq_hz"][0]), amplitude_mps2=float(res["amplitude_mps2"][0]),
        prominence=float(res["prominence"][0]), resolution_hz=fs / xx.size,
        is_clear=bool(res["is_clear"][0]), band_hz=(lo, hi),
    )


def dominant_frequency_psd(psd: PsdResult, band_hz=SWAY_BAND_HZ,
                           clear_threshold: float = CLEAR_PROMINENCE) -> DominantFrequency:
    """Dominant frequency from a Welch PSD (e.g. a whole log streamed with :class:`WelchAccumulator`).

    Parameters
    ----------
    psd : PsdResult
        One-sided PSD.
    band_hz : (float, float)
        Band searched [Hz], edges inclusive.
    clear_threshold : float
        Prominence threshold of a "clear" peak.

    Returns
    -------
    DominantFrequency
        ``amplitude_mps2`` is the peak amplitude of the sine that would give the peak PSD
        with this window: ``sqrt(2 * P_peak * ENBW)``, ``ENBW = fs sum(w^2) / (sum w)^2`` [Hz].

    Notes
    -----
    Same log-parabola interpolation and prominence as :func:`dominant_frequency`, on the
    PSD bins (no zero padding).  Averaging over segments shrinks the noise fluctuation of the
    median and of the peak, so for the same data the PSD prominence is a steadier (usually
    lower for noise) figure than a single periodogram's.
    """
    lo, hi = check_band(band_hz, psd.fs_hz)
    freq = np.asarray(psd.freq_hz)
    in_band = (freq >= lo) & (freq <= hi)
    if in_band.sum() < 3:
        raise AnalysisError(
            f"the PSD has only {int(in_band.sum())} bins in {lo:g}-{hi:g} Hz (resolution "
            f"{psd.resolution_hz:g} Hz); use a longer segment_s"
        )
    power = np.asarray(psd.psd_m2ps4_per_hz, dtype=float)[None, :]
    f_pk, p_pk, prom = _peak_from_power(power, freq, in_band, np.flatnonzero(in_band))
    n = int(round(psd.fs_hz / psd.resolution_hz))
    w = get_window(psd.window, n)
    enbw_hz = psd.fs_hz * float(w @ w) / float(w.sum()) ** 2
    return DominantFrequency(
        freq_hz=float(f_pk[0]), amplitude_mps2=float(np.sqrt(2.0 * p_pk[0] * enbw_hz)),
        prominence=float(prom[0]), resolution_hz=psd.resolution_hz,
        is_clear=bool(prom[0] >= clear_threshold), band_hz=(lo, hi),
    )
