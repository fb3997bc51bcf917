"""The track level and slope profiled out of a simulated comparison (carsway.diagnose.trackfit)."""

from dataclasses import replace

import numpy as np
import pytest
from diagnose_helpers import plateau_features

from carsway.diagnose.config import DiagnoseConfig
from carsway.diagnose.refine import _chi2
from carsway.diagnose.trackfit import MAX_LEVEL_FACTOR, profile_track


def _model_of(rec, level, slope):
    """A 'simulated model' that is the recording seen through a track of another level and slope."""
    v = rec.speeds_mps
    g = level * (30.0 * rec.band_centres_hz[None, :] / v[:, None]) ** slope
    return replace(rec, source="model", band_level=rec.band_level / g[:, None, :],
                   class_level=rec.class_level / g[:, None, None, :])


@pytest.fixture(scope="module")
def rec():
    return plateau_features(3)


def _mask(rec):
    return np.isfinite(rec.band_level) & (rec.band_level > 0) & rec.ok_bins()[:, None, None]


def test_level_and_slope_are_recovered(rec):
    # the model's spectra are the recording's divided by 1.6 (30 f / V)^0.25: the profile must find both
    model = _model_of(rec, 1.6, 0.25)
    th = {"track.level": 0.8, "track.slope": -0.1}
    out, th2 = profile_track(rec, model, th, DiagnoseConfig(), _mask(rec))
    assert th2["track.level"] == pytest.approx(0.8 * 1.6, rel=1e-3)
    assert th2["track.slope"] == pytest.approx(-0.1 + 0.25, abs=1e-3)
    assert np.allclose(out.band_level[_mask(rec)], rec.band_level[_mask(rec)], rtol=1e-3)
    assert th["track.level"] == 0.8            # the caller's values are not changed
    # the chi^2 of the comparison falls to (nearly) zero: the track explained all of the difference
    chi_raw = _chi2(rec, model, None, th, DiagnoseConfig(), _mask(rec), profile=False)[0]
    chi = _chi2(rec, model, None, th, DiagnoseConfig(), _mask(rec))[0]
    assert chi_raw > 100 and chi < 1e-3 * chi_raw


def test_the_correction_is_bounded(rec):
    # a factor of 20 is far outside the first-order neighbourhood: the level moves by MAX_LEVEL_FACTOR only
    model = _model_of(rec, 20.0, 0.0)
    _, th = profile_track(rec, model, {"track.level": 1.0, "track.slope": 0.0}, DiagnoseConfig(), _mask(rec))
    assert th["track.level"] == pytest.approx(MAX_LEVEL_FACTOR)


def test_a_model_that_fits_is_left_alone_and_an_empty_mask_changes_nothing(rec):
    th = {"track.level": 1.0, "track.slope": 0.0}
    out, th2 = profile_track(rec, rec, th, DiagnoseConfig(), _mask(rec))
    assert th2 == th and out is rec
    model = _model_of(rec, 2.0, 0.0)
    out, th2 = profile_track(rec, model, th, DiagnoseConfig(), np.zeros_like(_mask(rec)))
    assert out is model and th2 is th


def test_the_noise_floor_is_added_after_the_scaling(rec):
    # the recording = response + white floor; the model's response is 2x too strong: the profile halves the
    # response and leaves the floor, so the comparison fits where the floor dominates too
    floor = 1e-6
    resp = rec.band_level
    meas = replace(rec, band_level=resp + floor)
    model = replace(rec, source="model", band_level=2.0 * resp)
    th = {"track.level": 1.0, "track.slope": 0.0, "noise.carbody_front_y": floor, "noise.bogie_front_y": floor}
    _, th2 = profile_track(meas, model, th, DiagnoseConfig(), _mask(rec))
    assert th2["track.level"] == pytest.approx(0.5, rel=1e-3)
    assert th2["track.slope"] == pytest.approx(0.0, abs=1e-3)
