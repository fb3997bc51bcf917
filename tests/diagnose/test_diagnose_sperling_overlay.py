"""The report's Sperling comparison of recording and models (Diagnosis.sperling_comparison).

Hand-made model features on a synthetic recording (diagnose_helpers.plateau_features): the numbers
checked are the offsets put in, so no simulation is needed.  The end-to-end check on the README sample
is in test_diagnose_twin.py.
"""

from dataclasses import replace

import numpy as np
import pytest

from carsway.diagnose.config import DiagnoseConfig
from carsway.diagnose.diagnosis import Diagnosis
from carsway.diagnose.verdict import Verdict
from carsway.errors import ParameterError
from carsway.model.param_files import load_vehicle
from carsway.report.diagnose_report import sperling_line
from diagnose_helpers import plateau_features


def _diagnosis(overlay):
    rec = plateau_features(3)
    return rec, Diagnosis(Verdict("nothing_missing", "nothing is missing", "high"), load_vehicle("original"),
                          DiagnoseConfig(), rec, overlay=overlay)


def test_largest_difference_before_and_after():
    rec, _ = _diagnosis({})
    before = replace(rec, sperling=rec.sperling - 0.2)
    after_w = rec.sperling.copy()
    i, j = 1, 0  # 160 km/h, carbody_front_y (the only carbody channel)
    after_w[i, j] += 0.05
    after = replace(rec, sperling=after_w)
    _, d = _diagnosis({"segment_s": 400.0, "before": before, "after": after})
    sp = d.sperling_comparison()
    carbody = sp["rows"]
    # one row per diagnosed bin of the carbody channel (the bogie channel has no Sperling index)
    assert {r["channel"] for r in carbody} == {"carbody_front_y"}
    assert len(carbody) == int(np.isfinite(rec.sperling[:, 0]).sum()) == 3
    assert sp["largest_before"]["difference"] == pytest.approx(-0.2)
    assert sp["largest_after"]["difference"] == pytest.approx(0.05)
    assert sp["largest_after"]["speed_bin"] == rec.bins[i].label
    assert sp["segment_s"] == 400.0
    line = sperling_line({"sperling": sp})
    assert "before -0.20" in line and "after +0.05" in line and "400 s" in line
    # diagnosis.json carries it
    assert d.to_dict()["sperling"]["largest_after"]["channel"] == "carbody_front_y"


def test_without_a_report_simulation_the_finals_features_are_drawn():
    rec, d = _diagnosis({})
    assert d.overlay_features() == {"before": None, "after": None}
    assert d.sperling_comparison() == {}
    assert sperling_line({"sperling": {}}) is None
    # features from the spectral model (no simulation): said so, not "simulated 100 s"
    sp = {"segment_s": None, "largest_after": {"difference": 0.1, "channel": "carbody_front_y", "speed_kmh": 160.0}}
    assert "models from the spectral model" in sperling_line({"sperling": sp})


@pytest.mark.parametrize("bad", [-1.0, 5.0])
def test_report_length_must_exceed_the_settling(bad):
    with pytest.raises(ParameterError, match="sim_report_s"):
        DiagnoseConfig(sim_report_s=bad)


def test_a_diagnosis_pickled_before_the_overlay_field_loads_with_its_default():
    # twin_suite.py --rescore unpickles diagnoses stored by older code (--keep): pickle calls __setstate__
    # with the stored __dict__
    _, d = _diagnosis({"segment_s": 400.0})
    state = dict(d.__dict__)
    del state["overlay"]
    old = Diagnosis.__new__(Diagnosis)
    old.__setstate__(state)
    assert old.overlay == {} and old.outcome == "nothing_missing" and old.decision == {}
    new = Diagnosis.__new__(Diagnosis)
    new.__setstate__(dict(d.__dict__))
    assert new.overlay == {"segment_s": 400.0}
