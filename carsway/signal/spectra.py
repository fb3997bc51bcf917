"""Spectra of acceleration signals: Welch PSD (also streamed), amplitude spectrum, STFT, band power.

These are the "frequency domain" views of the carbody-swaying study (Fig. 1a/d, 12b,
15b/e/f): an amplitude spectrum that reads a sine's peak amplitude at its bin, an STFT
scaled the same way, and a Welch power spectral density for long logs.

Conventions
-----------
* One-sided spectra; frequencies from 0 to the Nyquist frequency ``fs_hz / 2``.
* Windows are periodic (DFT-even) windows, as ``scipy.signal.get_window`` gives them.
* FFTs are NumPy's (pocketfft, as ``scipy.fft``); ``scipy.signal`` is imported only by :func:`stft`
  (importing it costs 0.8 s, a third of analysing a one-hour log).
* Amplitude spectra are *peak* amplitudes: ``A_k = 2 |X_k| / sum(w)`` (``|X_k| / sum(w)`` at
  DC and at the Nyquist bin of an even length), the coherent-gain ("window-amplitude")
  correction, so a sine of peak amplitude 0.5 m/s^2 on a bin reads 0.5.
* The PSD is a density [(m/s^2)^2/Hz]: ``P_k = c |X_k|^2 / (fs * sum(w^2))`` with ``c = 2``
  except at DC and Nyquist (``c = 1``), so ``sum(P) * df`` is the mean square (Parseval).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.lib.stride_tricks import sliding_window_view

from carsway.errors import AnalysisError, ParameterError
from carsway.signal._common import (
    as_records,
    as_signal,
    check_band,
    check_fs,
    chunk_rows,
    detrend_rows,
    get_window,
    nan_rows,
    seconds_to_samples,
    windows_with_nan,
    check_choice,
    DETRENDS,
)


def _one_sided_factor(n_fft: int) -> np.ndarray:
    """Per-bin factor that folds the negative frequencies of an ``n_fft``-point rfft (1 at DC/Nyquist, else 2)."""
    c = np.full(n_fft // 2 + 1, 2.0)
    c[0] = 1.0
    if n_fft % 2 == 0:
        c[-1] = 1.0
    return c


# --------------------------------------------------------------------------- Welch PSD


@dataclass(frozen=True, eq=False)  # holds arrays: identity equality, no hash of arrays
class PsdResult:
    """One-sided Welch power spectral density.

    Attributes
    ----------
    freq_hz : numpy.ndarray
        Bin frequencies [Hz], 0 ... fs/2.
    psd_m2ps4_per_hz : numpy.ndarray
        Power spectral density [(m/s^2)^2/Hz].
    n_averages : int
        Number of segments averaged.
    fs_hz, segment_s, resolution_hz : float
        Sample rate [Hz], segment length [s] (as realised in whole samples), bin spacing [Hz].
    n_skipped : int
        Segments not used because they contained NaN (a gap).
    overlap : float
        Fractional overlap of successive segments.
    window : str
        Window name.
    """

    freq_hz: np.ndarray
    psd_m2ps4_per_hz: np.ndarray
    n_averages: int
    fs_hz: float
    segment_s: float
    resolution_hz: float
    n_skipped: int = 0
    overlap: float = 0.5
    window: str = "hann"

    def to_pandas(self) -> pd.DataFrame:
        """Columns ``freq_hz``, ``psd_m2ps4_per_hz``; the scalars are in ``DataFrame.attrs``."""
        df = pd.DataFrame({"freq_hz": self.freq_hz, "psd_m2ps4_per_hz": self.psd_m2ps4_per_hz})
        df.attrs.update(
            n_averages=self.n_averages, n_skipped=self.n_skipped, fs_hz=self.fs_hz,
            segment_s=self.segment_s, resolution_hz=self.resolution_hz, overlap=self.overlap,
            window=self.window,
        )
        return df


class WelchAccumulator:
    """Welch PSD of one long signal fed block by block, in bounded memory.

    ``add`` may be called with consecutive blocks of any length; the samples that do not
    yet complete a segment are carried to the next call, so the result equals
    :func:`welch_psd` on the concatenation of all blocks (to rounding).  Segments that
    contain NaN are skipped and counted.

    Parameters
    ----------
    fs_hz : float
        Sample rate [Hz].
    segment_s : float
        Segment length [s]; rounded to whole samples.
    overlap : float
        Fractional overlap of successive segments, ``0 <= overlap < 1``; the step is
        ``segment - round(overlap * segment)`` samples.
    window : str
        Window name (see module notes), default Hann.
    detrend : {"constant", "linear", "none"}
        Per-segment detrending before windowing (as ``scipy.signal.welch``; default removes the mean,
        which keeps gravity on a vertical channel out of the low bins).

    Notes
    -----
    Welch, P. D. (1967), "The use of fast Fourier transform for the estimation of power spectra",
    IEEE Trans. Audio Electroacoust. 15(2):70-73, DOI 10.1109/TAU.1967.1161901.  Scaling as
    ``scipy.signal.welch(..., scaling="density", average="mean")``.
    """

    def __init__(self, fs_hz: float, segment_s: float = 20.0, overlap: float = 0.5,
                 window: str = "hann", detrend: str = "constant"):
        self.fs_hz = check_fs(fs_hz)
        self.nperseg = seconds_to_samples(segment_s, self.fs_hz, "segment_s")
        if not (0.0 <= float(overlap) < 1.0):
            raise ParameterError(f"overlap={overlap!r} must satisfy 0 <= overlap < 1")
        self.overlap = float(overlap)
        self.step = self.nperseg - int(round(self.overlap * self.nperseg))
        self.window = window
        self.detrend = check_choice(detrend, DETRENDS, "detrend")
        self._win = get_window(window, self.nperseg)
        self._tail = np.empty(0)
        self._sum = np.zeros(self.nperseg // 2 + 1)
        self._n = 0
        self._n_skipped = 0
        self._n_samples = 0

    def add(self, x_block) -> None:
        """Add the next block of samples [m/s^2] (NaN marks gaps)."""
        block = as_signal(x_block, "x_block")
        self._n_samples += block.size
        buf = block if self._tail.size == 0 else np.concatenate((self._tail, block))
        n = buf.size
        if n < self.nperseg:
            self._tail = buf.copy()
            return
        n_seg = (n - self.nperseg) // self.step + 1
        view = sliding_window_view(buf, self.nperseg)[:: self.step][:n_seg]
        for sl in chunk_rows(n_seg, self.nperseg):
            segs = view[sl]
            bad = nan_rows(segs)
            self._n_skipped += int(bad.sum())
            good = segs[~bad] if bad.any() else segs
            if good.shape[0]:
                self._sum += _periodogram_sum(good, self._win, self.detrend)
                self._n += good.shape[0]
        self._tail = buf[n_seg * self.step:].copy()

    def result(self) -> PsdResult:
        """The averaged PSD so far.

        Raises
        ------
        AnalysisError
            If no complete segment without NaN has been seen.
        """
        seg_s = self.nperseg / self.fs_hz
        if self._n == 0:
            if self._n_skipped == 0:
                raise AnalysisError(
                    f"signal of {self._n_samples / self.fs_hz:g} s is shorter than one Welch segment "
                    f"of {seg_s:g} s; pass a shorter segment_s"
                )
            raise AnalysisError(
                f"all {self._n_skipped} Welch segments of {seg_s:g} s contain NaN (gaps); "
                f"no PSD can be estimated - pass a shorter segment_s or fill the gaps"
            )
        scale = _one_sided_factor(self.nperseg) / (self.fs_hz * float(self._win @ self._win))
        return PsdResult(
            freq_hz=np.fft.rfftfreq(self.nperseg, 1.0 / self.fs_hz),
            psd_m2ps4_per_hz=self._sum / self._n * scale,
            n_averages=self._n,
            fs_hz=self.fs_hz,
            segment_s=seg_s,
            resolution_hz=self.fs_hz / self.nperseg,
            n_skipped=self._n_skipped,
            overlap=self.overlap,
            window=self.window,
        )


def _periodogram_sum(segs: np.ndarray, win: np.ndarray, detrend: str) -> np.ndarray:
    """Sum over rows of ``|rfft(w * detrend(seg))|^2``, with one temporary of the segments' size."""
    if detrend == "constant":
        tmp = segs - segs.mean(axis=-1, keepdims=True)
        tmp *= win
    else:
        tmp = detrend_rows(segs, detrend)
        tmp *= win
    spec = np.fft.rfft(tmp, axis=-1)
    del tmp
    flat = spec.view(np.float64)  # interleaved re, im
    np.square(flat, out=flat)
    s = flat.sum(axis=0)
    return s[0::2] + s[1::2]


def welch_psd(x, fs_hz: float, segment_s: float = 20.0, overlap: float = 0.5,
              window: str = "hann", detrend: str = "constant") -> PsdResult:
    """One-sided Welch power spectral density of an acceleration signal.

    Parameters
    ----------
    x : array_like
        Acceleration [m/s^2], uniformly sampled; NaN marks gaps.
    fs_hz : float
        Sample rate [Hz].
    segment_s : float
        Segment length [s] (resolution ``1 / segment_s`` Hz).
    overlap : float
        Fractional segment overlap, ``0 <= overlap < 1``.
    window : str
        Window name, default Hann.
    detrend : {"constant", "linear", "none"}
        Per-segment detrending.

    Returns
    -------
    PsdResult

    Raises
    ------
    AnalysisError
        If the signal is shorter than one segment or every segment contains NaN.

    Notes
    -----
    Segments containing NaN are skipped (counted in ``n_skipped``); segments start at
    multiples of the step from the first sample, whether or not they are skipped, so the
    result does not depend on where the gaps are.  Without NaN the result equals
    ``scipy.signal.welch(x, fs_hz, window, nperseg, noverlap, detrend=detrend)``.
    Parseval: ``sum(psd) * resolution_hz`` is the mean square of the windowed, detrended
    segments (exactly the mean square for a rectangular window without overlap).
    See :class:`WelchAccumulator` for the reference.
    """
    acc = WelchAccumulator(fs_hz, segment_s=segment_s, overlap=overlap, window=window, detrend=detrend)
    acc.add(x)
    return acc.result()


# --------------------------------------------------------------------------- amplitude spectrum


@dataclass(frozen=True, eq=False)  # holds arrays: identity equality, no hash of arrays
class SpectrumResult:
    """Single-sided peak amplitude spectrum.

    Attributes
    ----------
    freq_hz : numpy.ndarray
        Bin frequencies [Hz].
    amplitude_mps2 : numpy.ndarray
        Peak amplitude per bin [m/s^2] (coherent-gain corrected).
    fs_hz, resolution_hz : float
        Sample rate and bin spacing [Hz].
    window : str
        Window name.
    """

    freq_hz: np.ndarray
    amplitude_mps2: np.ndarray
    fs_hz: float
    resolution_hz: float
    window: str = "hann"

    def to_pandas(self) -> pd.DataFrame:
        """Columns ``freq_hz``, ``amplitude_mps2``."""
        df = pd.DataFrame({"freq_hz": self.freq_hz, "amplitude_mps2": self.amplitude_mps2})
        df.attrs.update(fs_hz=self.fs_hz, resolution_hz=self.resolution_hz, window=self.window)
        return df


def amplitude_spectrum(x, fs_hz: float, window: str = "hann", detrend: str = "constant") -> SpectrumResult:
    """Single-sided peak amplitude spectrum of a gap-free interval.

    Parameters
    ----------
    x : array_like
        Acceleration [m/s^2]; must not contain NaN.
    fs_hz : float
        Sample rate [Hz].
    window : str
        Window name, default Hann (rectangular: ``"rectangular"``).
    detrend : {"constant", "linear", "none"}
        Removed before windowing (default: the mean, e.g. gravity on a vertical channel).

    Returns
    -------
    SpectrumResult

    Raises
    ------
    AnalysisError
        If ``x`` contains NaN or has fewer than 2 samples.

    Notes
    -----
    ``A_k = c_k |X_k| / sum(w)`` with ``X = rfft(w * x)``, ``c_k = 2`` except at DC and the
    Nyquist bin of an even length (``c_k = 1``).  Coherent-gain correction as in Harris, F. J.
    (1978), "On the use of windows for harmonic analysis with the discrete Fourier transform",
    Proc. IEEE 66(1):51-83, DOI 10.1109/PROC.1978.10837.  A sine between bins reads low by the
    window's scalloping loss (Hann: up to 15 %); use :func:`carsway.signal.dominant_frequency`
    for an interpolated peak.
    """
    fs = check_fs(fs_hz)
    x = as_signal(x)
    if x.size < 2:
        raise AnalysisError(f"amplitude spectrum needs at least 2 samples, got {x.size}")
    n_bad = int((~np.isfinite(x)).sum())
    if n_bad:
        raise AnalysisError(
            f"amplitude spectrum of an interval with {n_bad} NaN samples (gaps); "
            f"choose a gap-free interval or use welch_psd, which skips segments with gaps"
        )
    w = get_window(window, x.size)
    spec = np.fft.rfft(detrend_rows(x, detrend) * w)
    amp = np.abs(spec) * (_one_sided_factor(x.size) / w.sum())
    return SpectrumResult(
        freq_hz=np.fft.rfftfreq(x.size, 1.0 / fs), amplitude_mps2=amp, fs_hz=fs,
        resolution_hz=fs / x.size, window=window,
    )


# --------------------------------------------------------------------------- STFT


@dataclass(frozen=True, eq=False)  # holds arrays: identity equality, no hash of arrays
class StftResult:
    """Short-time amplitude spectrum (magnitude of the STFT, scaled like :func:`amplitude_spectrum`).

    Attributes
    ----------
    time_s : numpy.ndarray
        Frame centre times [s] (plus ``time_offset_s``).
    freq_hz : numpy.ndarray
        Bin frequencies [Hz] (up to ``fmax_hz`` if given).
    amplitude_mps2 : numpy.ndarray
        ``[n_freq, n_time]`` peak amplitudes [m/s^2]; a frame touching NaN is a NaN column.
    window_s, hop_s, fs_hz : float
        Frame length and hop [s] (as realised in samples), sample rate [Hz].
    window : str
        Window name.
    n_nan_frames : int
        Frames not evaluated because they touch a gap.
    """

    time_s: np.ndarray
    freq_hz: np.ndarray
    amplitude_mps2: np.ndarray
    window_s: float
    hop_s: float
    fs_hz: float
    window: str = "hann"
    n_nan_frames: int = 0

    def to_pandas(self) -> pd.DataFrame:
        """Tidy table: one row per (time, frequency) with columns ``time_s``, ``freq_hz``, ``amplitude``."""
        n_f, n_t = self.amplitude_mps2.shape
        df = pd.DataFrame({
            "time_s": np.tile(self.time_s, n_f),
            "freq_hz": np.repeat(self.freq_hz, n_t),
            "amplitude": self.amplitude_mps2.reshape(-1),
        })
        df.attrs.update(unit="m/s^2", window_s=self.window_s, hop_s=self.hop_s, fs_hz=self.fs_hz,
                        window=self.window, n_nan_frames=self.n_nan_frames)
        return df


def stft(x, fs_hz: float, window_s: float = 10.0, hop_s: float = 1.0, fmax_hz: float | None = None,
         window: str = "hann", time_offset_s: float = 0.0) -> StftResult:
    """Short-time Fourier transform amplitude (Fig. 1a / 15e,f of the swaying study).

    Parameters
    ----------
    x : array_like
        Acceleration [m/s^2]; NaN marks gaps.
    fs_hz : float
        Sample rate [Hz].
    window_s : float
        Frame length [s] (resolution ``1 / window_s`` Hz).
    hop_s : float
        Frame step [s].
    fmax_hz : float, optional
        Keep only frequencies up to this [Hz] (saves memory on long logs).
    window : str
        Window name, default Hann.
    time_offset_s : float
        Added to the frame times (the recording clock of sample 0) [s].

    Returns
    -------
    StftResult

    Raises
    ------
    AnalysisError
        If ``x`` is shorter than one frame.

    Notes
    -----
    Built on ``scipy.signal.ShortTimeFFT`` (``fft_mode="onesided2X"``, ``scale_to="magnitude"``:
    its window, scaling, frame positions and frequencies), each frame's mean removed as
    ``stft_detrend(..., "constant")`` does; the frames are transformed in vectorised chunks.  Only frames lying wholly inside
    the signal are returned (no zero-padded border frames, whose amplitudes would read low), so the
    first frame is centred at ``window_s / 2``.  Frames are computed in chunks so that memory is
    bounded by the output, not by ``n_frames * frame_length``.
    """
    fs = check_fs(fs_hz)
    x = as_signal(x)
    m = seconds_to_samples(window_s, fs, "window_s")
    hop = seconds_to_samples(hop_s, fs, "hop_s")
    if x.size < m:
        raise AnalysisError(
            f"signal of {x.size / fs:g} s is shorter than one STFT frame of {m / fs:g} s; pass a shorter window_s"
        )
    import scipy.signal  # here, not at module level: see the module docstring

    sft = scipy.signal.ShortTimeFFT(np.array(get_window(window, m)), hop, fs,
                                    fft_mode="onesided2X", scale_to="magnitude")
    # Frame p covers samples [p*hop - m_num_mid, p*hop - m_num_mid + m); keep the frames wholly inside.
    mid = sft.m_num_mid
    p0 = -(-mid // hop)
    p1 = (x.size - m + mid) // hop + 1
    freq = sft.f
    n_keep = freq.size if fmax_hz is None else int(np.searchsorted(freq, float(fmax_hz), side="right"))
    if n_keep < 1:
        raise ParameterError(f"fmax_hz={fmax_hz!r} keeps no frequency bin")
    starts = np.arange(p0, p1) * hop - mid
    bad = windows_with_nan(x, starts, m)
    xs = np.where(np.isfinite(x), x, 0.0) if bad.any() else x
    out = np.empty((n_keep, p1 - p0))
    # ShortTimeFFT.stft_detrend loops over frames in Python (~50 us a frame); the same
    # frames, window and one-sided 2X magnitude scaling are computed here in vectorised
    # chunks instead (magnitudes identical: tests/signal/test_spectra.py compares them).
    frames_all = sliding_window_view(xs, m)
    win = np.asarray(sft.win).conj()
    fac = np.full(sft.f_pts, 2.0)
    fac[0] = 1.0
    if sft.mfft % 2 == 0:
        fac[-1] = 1.0
    for sl in chunk_rows(p1 - p0, sft.mfft):
        fr = frames_all[starts[sl]]
        fr = fr - fr.mean(axis=1, keepdims=True)
        spec = np.abs(np.fft.rfft(fr * win, n=sft.mfft, axis=1)[:, :n_keep])
        out[:, sl] = (spec * fac[:n_keep]).T
    out[:, bad] = np.nan
    return StftResult(
        time_s=np.arange(p0, p1) * (hop / fs) + float(time_offset_s), freq_hz=freq[:n_keep], amplitude_mps2=out,
        window_s=m / fs, hop_s=hop / fs, fs_hz=fs, window=window, n_nan_frames=int(bad.sum()),
    )


# --------------------------------------------------------------------------- band power


def band_power(records_2d_or_1d, fs_hz: float, band_hz) -> np.ndarray | float:
    """Mean square of the part of each row that lies in a frequency band (Parseval-consistent).

    Parameters
    ----------
    records_2d_or_1d : array_like
        ``[n_records, n_samples]`` or one signal [m/s^2].
    fs_hz : float
        Sample rate [Hz].
    band_hz : (float, float)
        Band [Hz], edges inclusive; ``(0, fs/2)`` gives the whole mean square.

    Returns
    -------
    numpy.ndarray or float
        Mean square in the band [m^2/s^4] per row (a float for 1-D input); NaN for rows with NaN.

    Notes
    -----
    Rectangular window, no detrending: ``ms = sum_{f_k in band} c_k |X_k|^2 / N^2`` with
    ``c_k = 2`` except at DC and Nyquist (``c_k = 1``), so that the whole band gives
    ``mean(x**2)`` exactly (Parseval).  A component between bins leaks into neighbouring bins;
    its power is kept only insofar as the band covers them.
    """
    fs = check_fs(fs_hz)
    one = np.ndim(records_2d_or_1d) == 1
    rec = as_records(records_2d_or_1d)
    lo, hi = check_band(band_hz, fs, allow_zero=True)
    n_rec, n = rec.shape
    freq = np.fft.rfftfreq(n, 1.0 / fs)
    c = np.where((freq >= lo) & (freq <= hi), _one_sided_factor(n), 0.0) / float(n) ** 2
    out = np.full(n_rec, np.nan)
    good = np.flatnonzero(~nan_rows(rec))
    for sl in chunk_rows(good.size, n):
        spec = np.fft.rfft(rec[good[sl]], axis=-1)
        out[good[sl]] = (spec.real**2 + spec.imag**2) @ c
    return float(out[0]) if one else out
