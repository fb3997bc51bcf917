"""The min/max envelope that keeps long time histories cheap to draw."""

import numpy as np

from carsway.report.html import envelope


def test_envelope_keeps_extremes_order_and_gaps():
    t = np.arange(100_000) / 50.0
    x = np.sin(2 * np.pi * 0.9 * t) * (1 + t / t[-1])
    x[40_000:40_100] = np.nan  # a 2 s gap
    tt, xx = envelope(t, x, n_bins=500)
    assert tt.size == xx.size == 1000
    assert np.all(np.diff(tt) >= 0)  # time order kept inside each bin
    assert np.nanmax(xx) == np.nanmax(x) and np.nanmin(xx) == np.nanmin(x)
    gap_bins = np.isnan(xx)
    assert gap_bins.any() and np.all((tt[gap_bins] > 790) & (tt[gap_bins] < 810))


def test_short_trace_is_unchanged():
    t = np.arange(100.0)
    x = np.cos(t)
    tt, xx = envelope(t, x, n_bins=500)
    np.testing.assert_array_equal(tt, t)
    np.testing.assert_array_equal(xx, x)
