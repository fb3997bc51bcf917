"""Residual map: noise is not a finding; a real excess is, with the right words."""

from dataclasses import replace

import numpy as np

from diagnose_helpers import plateau_features

from carsway.diagnose.collapse import collapse_scores, describe
from carsway.diagnose.residuals import residual_map

def _features(seed, extra_db=0.0):
    return plateau_features(seed, extra_db)


def test_two_realisations_of_the_same_process_agree():
    # the chance of a false finding per map is about 2.5 % by construction (Bonferroni); over 6 pairs
    # of independent realisations at most one may show one
    false = 0
    for s in range(6):
        rm = residual_map(_features(10 + s), _features(100 + s), floor_db=0.5)
        false += int(rm.significant.any())
        assert rm.p_value() > 1e-3
    assert false <= 1


def test_an_excess_is_found_and_described():
    meas, model = _features(1, extra_db=10.0), _features(2)
    rm = residual_map(meas, model, floor_db=0.5)
    assert rm.significant.any()
    col = describe(rm, meas, model)
    f = col.findings[0]
    assert f.channel == "carbody_front_y" and f.sign == 1
    assert 0.7 < f.freq_hz < 1.2 and f.speed_lo_kmh >= 189 and f.mean_db > 4
    text = col.sentences[0]
    assert "between 190 and 210 km/h the recorded carbody_front_y" in text and "above the model" in text
    assert "the bogie channels agree with the model" in text


def test_collapse_scores_pick_the_coordinate_the_residual_follows():
    base = _features(3)
    # a constant 4 dB excess: explained by "constant"
    model = replace(base, band_level=base.band_level / 10 ** 0.4, band_nu=np.full(base.band_nu.shape, np.inf))
    meas = replace(base, band_nu=np.full(base.band_nu.shape, 400.0))
    sc = collapse_scores(residual_map(meas, model, floor_db=0.3))
    assert sc["constant"] > 0.95
    # an excess that depends on wavelength V/f only (a track-shape error): wavelength beats frequency
    v = base.speeds_mps[:, None, None]
    fc = base.band_centres_hz[None, None, :]
    lam = v / fc
    shape_db = 6.0 * np.tanh((lam - 40.0) / 20.0)
    model = replace(base, band_level=base.band_level / 10 ** (shape_db / 10), band_nu=np.full(base.band_nu.shape, np.inf))
    sc = collapse_scores(residual_map(meas, model, floor_db=0.3))
    assert sc["wavelength"] > sc["frequency"] and sc["wavelength"] > 0.7
