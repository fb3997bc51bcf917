"""Rule 11's challengers (carsway.diagnose.challenge): the reference with one re-tune parameter moved."""

from types import SimpleNamespace

import numpy as np
import pytest

from carsway.diagnose.challenge import STEPS, challengers
from carsway.diagnose.predict import Structure, retune_spec
from carsway.diagnose.twin import twin_baseline


def test_each_parameter_is_moved_alone_by_whole_stated_uncertainties_inside_the_re_tune_bounds():
    params = twin_baseline("original")
    ref = SimpleNamespace(structure=Structure(retune=("creep.reduction",)),
                          theta={"track.level": 1.2, "retune.creep.reduction": 0.6})
    names = ["carbody.yaw_inertia_kgm2", "creep.reduction"]
    ch = challengers(params, ref, names)
    assert [(d, x) for d, x, _, _ in ch] == [(d, x) for d in names for x in STEPS]
    for d, x, st, th in ch:
        # one parameter more than the reference's re-tune at most, none twice
        assert sorted(st.retune) == sorted(set(st.retune)) and set(st.retune) == {"creep.reduction", d}
        v0, u, spec = params.get(d), params.uncertainty(d), retune_spec(params, d)
        want = float(np.clip(v0 * (1.0 + u) ** x, spec.lo, spec.hi))
        assert th[f"retune.{d}"] == pytest.approx(want)
        assert spec.lo <= th[f"retune.{d}"] <= spec.hi
        # everything else at the reference's values
        others = {k: v for k, v in th.items() if k != f"retune.{d}"}
        assert others == {k: v for k, v in ref.theta.items() if k != f"retune.{d}"}
    # one stated uncertainty up is the file value times (1 + u), as retune.n_uncertainties counts it
    d = "carbody.yaw_inertia_kgm2"
    up1 = next(th for dd, x, _, th in ch if dd == d and x == 1.0)
    assert up1[f"retune.{d}"] == pytest.approx(params.get(d) * (1.0 + params.uncertainty(d)))


def test_a_parameter_without_a_stated_uncertainty_is_not_a_challenger():
    params = twin_baseline("original")
    ref = SimpleNamespace(structure=Structure(), theta={})
    assert challengers(params, ref, ["geometry.half_wheelbase_m"]) == []  # a fixed dimension
    assert challengers(params, ref, []) == []
