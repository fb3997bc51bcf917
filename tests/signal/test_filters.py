"""The analysis chain's own filters against scipy.signal (the reference they replace at run time)."""

import numpy as np
import pytest
import scipy.signal

from carsway.errors import AnalysisError, ParameterError
from carsway.signal._common import get_window
from carsway.signal.filters import (
    bandpass_zero_phase,
    butter_bandpass_gain,
    fast_fft_length,
    kaiser_lowpass,
)
from carsway.analysis.stream import StreamDecimator


@pytest.mark.parametrize("band, fs, order", [((0.5, 10.0), 50.0, 4), ((0.3, 10.0), 1000.0, 4), ((0.5, 3.0), 20.0, 2)])
def test_butterworth_gain_is_scipy_design(band, fs, order):
    # reference: |H|^2 of scipy.signal.butter's SOS design, from sosfreqz
    sos = scipy.signal.butter(order, band, btype="bandpass", fs=fs, output="sos")
    f = np.linspace(0.0, fs / 2, 2001)
    _, h = scipy.signal.sosfreqz(sos, worN=f, fs=fs)
    np.testing.assert_allclose(butter_bandpass_gain(f, band, fs, order), np.abs(h) ** 2, atol=1e-9)


def test_zero_phase_bandpass_matches_sosfiltfilt_in_the_interior():
    rng = np.random.default_rng(3)
    fs, band = 50.0, (0.5, 10.0)
    t = np.arange(0, 600, 1 / fs)
    x = rng.standard_normal(t.size) + 2.0 * np.sin(2 * np.pi * 0.9 * t) + 0.3  # noise, sway, offset
    sos = scipy.signal.butter(4, band, btype="bandpass", fs=fs, output="sos")
    pad = int(np.ceil(3 * fs / band[0]))
    ref = scipy.signal.sosfiltfilt(sos, x, padlen=pad)
    y = bandpass_zero_phase(x, fs, band)
    inner = slice(2 * pad, -2 * pad)
    assert np.max(np.abs(y[inner] - ref[inner])) < 1e-6 * np.std(x)
    # near the ends the edge handling differs, at the per-mille level of the signal (measured 1.1e-3)
    assert np.max(np.abs(y - ref)) < 0.005 * np.std(x)


def test_zero_phase_bandpass_passes_a_tone_and_keeps_gaps():
    fs = 50.0
    t = np.arange(0, 120, 1 / fs)
    x = 0.5 * np.sin(2 * np.pi * 2.0 * t)
    x[3000:3500] = np.nan  # a 10 s gap
    x[10:20] = np.nan  # a 10-sample run before it is too short to filter
    y = bandpass_zero_phase(x, fs, (0.5, 10.0))
    assert np.isnan(y[3000:3500]).all() and np.isnan(y[:10]).all()
    # a 2 Hz tone, well inside 0.5-10 Hz, keeps its amplitude away from the run ends (|H|^2 > 0.9999)
    np.testing.assert_allclose(y[500:2500], x[500:2500], atol=2e-3)
    with pytest.raises(AnalysisError, match="Nyquist"):
        bandpass_zero_phase(x, fs, (0.5, 30.0))
    with pytest.raises(ParameterError):
        bandpass_zero_phase(x, fs, (0.5, 10.0), order=0)


def test_kaiser_lowpass_is_the_window_design():
    # reference: scipy.signal.kaiserord/firwin for the same ripple and transition (0.4..0.6 of fs/q)
    q = 20
    taps = kaiser_lowpass(q)
    numtaps, beta = scipy.signal.kaiserord(60.0, 0.2 / q * 2)
    assert abs(len(taps) - numtaps) <= 2 and len(taps) % 2 == 1
    ref = scipy.signal.firwin(len(taps), 0.5 / q * 2, window=("kaiser", beta))
    np.testing.assert_allclose(taps, ref, atol=1e-12)
    w, h = scipy.signal.freqz(taps, worN=4096, fs=1000.0)
    gain_db = 20 * np.log10(np.maximum(np.abs(h), 1e-300))
    assert np.max(np.abs(gain_db[w <= 0.4 * 50])) < 0.01  # pass band flat to 20 Hz (0.009 dB ripple)
    assert np.max(gain_db[w >= 0.6 * 50]) < -59.0  # 60 dB from 30 Hz


def test_stream_decimator_delay_and_blocks():
    fs, q = 1000.0, 20
    t = np.arange(0, 20, 1 / fs)
    x = np.sin(2 * np.pi * 1.3 * t)
    d = StreamDecimator(fs, fs / q)
    y = np.concatenate([d.process(x[a:b]) for a, b in [(0, 7), (7, 7), (7, 9000), (9000, 20000)]])
    assert d.delay_samples == (len(d.taps) - 1) / 2
    k = np.arange(y.size)
    tk = k / d.fs_out_hz - d.delay_s  # the time each output belongs to
    ok = tk > 0.5  # after the start (constant history before the first sample)
    np.testing.assert_allclose(y[ok], np.sin(2 * np.pi * 1.3 * tk[ok]), atol=2e-3)


def test_windows_equal_scipy_get_window():
    for name in ("hann", "hamming", "blackman", "blackmanharris", "flattop", "boxcar"):
        for n in (1, 2, 7, 256, 1001):
            np.testing.assert_allclose(get_window(name, n), scipy.signal.get_window(name, n, fftbins=True),
                                       atol=1e-15, err_msg=name)
    np.testing.assert_array_equal(get_window("rectangular", 8), np.ones(8))


def test_fast_fft_length():
    assert [fast_fft_length(n) for n in (1, 5, 7, 11, 97, 1000, 1025)] == [1, 5, 8, 12, 100, 1000, 1080]
    for n in range(1, 3000, 37):
        m = fast_fft_length(n)
        r = m
        for p in (2, 3, 5):
            while r % p == 0:
                r //= p
        assert m >= n and r == 1
        assert all(not _smooth(k) for k in range(n, m))


def _smooth(k):
    for p in (2, 3, 5):
        while k % p == 0:
            k //= p
    return k == 1
