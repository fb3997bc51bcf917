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


def test_the_vertex_is_local_to_the_best_point_and_clipped_to_the_grid():
    """Rule 13's estimate between grid points (carsway.diagnose.challenge.vertex).  The BIC differences are
    the seventh suite run's parameter-9017 and null-9015 (reference at x = -0.15 and -0.11, grid at
    -2, -1, +1, +2 stated uncertainties; benchmarks/challenge_stored.py on the stored diagnoses)."""
    from carsway.diagnose.challenge import vertex

    # an exact parabola with its minimum at 0.7: found wherever the points start
    x = np.array([-2.0, -1.0, 0.0, 1.0, 2.0])
    assert vertex(x, 3.0 * (x - 0.7) ** 2 + 5.0) == pytest.approx(0.7)
    assert vertex(x[::-1], (3.0 * (x - 0.7) ** 2)[::-1]) == pytest.approx(0.7)
    # far from a parabola over the whole grid: the three points around the best decide
    est = vertex([-0.15, -2, -1, 1, 2], [0.0, 1867.4, 1187.6, -1030.3, -1183.5])
    assert 1.5 < est < 2.0                       # the truth: +1.50 u, the parabola through 1, 2 and -0.15
    # the minimum beyond the grid's end is clipped to it; a concave triple gives the best point
    assert vertex(x, -x) == max(STEPS)
    assert vertex([0.0, 1.0, 2.0], [0.0, -1.0, -1.5]) == pytest.approx(2.0)
    assert vertex([-1.0, 0.0, 1.0], [0.0, -2.0, 0.0]) == pytest.approx(0.0)
    assert vertex([0.0, 1.0], [1.0, 0.0]) == 1.0


def test_the_vertex_spread_comes_from_resampled_speed_bins():
    from carsway.diagnose.challenge import vertex_spread

    x = np.array([-2.0, -1.0, 0.0, 1.0, 2.0])
    same = np.repeat(((x - 0.5) ** 2)[:, None], 5, axis=1)          # every bin says 0.5
    xv, sd = vertex_spread(x, same)
    assert xv == pytest.approx(0.5) and sd == pytest.approx(0.0, abs=1e-12)
    rng = np.random.default_rng(3)
    split = np.stack([(x - m) ** 2 for m in rng.uniform(-1.5, 1.5, 6)], axis=1)   # bins disagree
    xv, sd = vertex_spread(x, split)
    assert sd > 0.2 and xv == pytest.approx(vertex_spread(x, split)[0])         # seeded: repeatable
    assert np.isnan(vertex_spread(x, same[:, :2])[1])                           # two bins: no spread


def test_the_check_is_noted_as_a_name_against_re_tunes_or_as_the_re_tunes_alone():
    from carsway.diagnose.refine import _check_note

    ch = {"named": "conicity", "gain": 103.6, "margin": -285.5, "parameter": "primary.longitudinal_stiffness_npm",
          "x": -1.0, "items": 34, "reference_bic": 900.0, "challenger_bic": 510.9,
          "runner_up": {"parameter": "creep.reduction", "x": 2.0, "bic": 800.0},
          "estimate": {"parameter": "primary.longitudinal_stiffness_npm", "x": -1.23, "sd_x": 0.31}}
    assert _check_note(ch, True, True) == (
        "second-track check (rules 11, 12): conicity has a BIC lower by 103.6 than the re-tuned baseline and "
        "higher by 285.5 than the best of 32 simulated re-tunes (primary.longitudinal_stiffness_npm -1 u)")
    assert _check_note({**ch, "named": "baseline"}, False, False) == (
        "second-track check (rule 13): the best of 32 simulated re-tunes, primary.longitudinal_stiffness_npm -1 u, "
        "estimated -1.23 +- 0.31 u between the grid points, has a BIC lower by 389.1 than the baseline; the best "
        "of another parameter, creep.reduction +2 u, lower by 100.0 than the baseline")
    assert "no re-tune parameter" in _check_note({**ch, "margin": float("nan")}, False, True)


def test_rule_13s_check_runs_where_the_mismatch_is(monkeypatch):
    """challenge.retune_check: the reference against itself, in the screen bins (the spectral baseline's
    significant ones and the first usable one), with the other bins masked out."""
    import carsway.diagnose.challenge as mod

    seen = {}

    def fake(sim, rec, config, mask, params, ref, named, names):
        seen.update(bins=list(sim.bins), mask=mask.copy(), named=named)
        return {"named": named.key, "items": 34}

    monkeypatch.setattr(mod, "challenge", fake)
    params = twin_baseline("original")
    ref = SimpleNamespace(structure=Structure(), theta={}, key="baseline")
    mask = np.ones((5, 2, 3), bool)
    mask[2] = False                                     # a bin without usable cells
    sig = np.zeros((5, 2, 3), bool)
    sig[3, 1, 2] = True
    nuis = SimpleNamespace(residuals=SimpleNamespace(significant=sig))
    bins = mod.screen_bins(nuis, mask)
    assert list(bins) == [0, 3]
    sim = SimpleNamespace(layout=None, bins=np.arange(5))
    out = mod.retune_check(sim, None, SimpleNamespace(sim_segment_s=100.0), mask, params, ref,
                           ["carbody.yaw_inertia_kgm2"], bins)
    assert seen["bins"] == [0, 3] and seen["named"] is ref and out["bins"] == [0, 3] and out["segment_s"] == 100.0
    assert seen["mask"][[0, 3]].all() and not seen["mask"][[1, 2, 4]].any()
    mod.retune_check(sim, None, SimpleNamespace(sim_segment_s=100.0), mask, params, ref, ["carbody.yaw_inertia_kgm2"])
    assert seen["bins"] == [0, 1, 2, 3, 4]              # no screen: every bin
    assert mod.retune_check(sim, None, None, mask, params, ref, ["geometry.half_wheelbase_m"]) == {}
    # nothing significant: every usable bin
    assert list(mod.screen_bins(SimpleNamespace(residuals=SimpleNamespace(significant=sig & False)), mask)) == [0, 1, 3, 4]
