"""Features: band statistics against Monte Carlo, speed bins, unusable windows, gaps."""

import numpy as np

from diagnose_helpers import gaussian_signal, lorentz, recording

from carsway.diagnose.config import DiagnoseConfig
from carsway.diagnose.features import band_levels, decimate_channel, recording_features, window_spectra


def test_band_variance_matches_its_effective_averages():
    # var(ln S_band) = 1/nu (chi^2 with 2 nu degrees of freedom, notes section 10.2): check by Monte Carlo
    fs, seg, k = 50.0, 20.0, 12
    edges = np.array([0.5, 0.63, 1.0, 2.0, 4.0])
    rng = np.random.default_rng(4)
    psd = lorentz(1.0, 0.2, 0.01)
    logs, nus = [], None
    for _ in range(300):
        x = gaussian_signal(psd, int(seg * fs * (k + 1) / 2), fs, rng)
        f, _, p, _, _ = window_spectra({"c": x}, fs, seg)
        lv, nu = band_levels(f, p[:, 0].mean(axis=0), p.shape[0], edges)
        logs.append(np.log(lv))
        nus = nu
    var = np.var(np.array(logs), axis=0)
    assert np.allclose(var * nus, 1.0, rtol=0.25)


def test_bins_are_centred_on_round_speeds_and_short_bins_flagged():
    fs = 50.0
    rng = np.random.default_rng(5)
    n1, n2 = int(400 * fs), int(40 * fs)
    x = gaussian_signal(lorentz(1.0, 0.3, 0.01), n1 + n2, fs, rng)
    speed = lambda t: np.where(t < 400, 200 / 3.6, 160 / 3.6)  # noqa: E731  200 km/h, then 40 s at 160 km/h
    rec = recording({"carbody_y": x}, fs, speed)
    feats = recording_features([rec], ["carbody_y"], DiagnoseConfig())
    labels = [b.label for b in feats.bins]
    assert "190-210 km/h" in labels and "150-170 km/h" in labels
    short = [b for b in feats.bins if b.label == "150-170 km/h"][0]
    assert short.status == "too short" and "only" in short.message
    # the window that straddles the speed change is not used
    assert (feats.windows["reason"] == "speed not constant").any()


def test_gap_marks_the_windows_it_touches():
    fs = 100.0
    x = np.random.default_rng(6).normal(size=6000)
    x[3000:3010] = np.nan
    y, mask = decimate_channel(x, fs, 50.0)
    assert len(y) == 3000 and mask[1500:1505].all() and not mask[:1400].any() and np.all(np.isfinite(y))
