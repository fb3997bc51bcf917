"""The simulation back-end keeps a batch when one of its vehicles leaves the track, and shares its
batches out over processes by a cost model."""

import numpy as np
import pytest

from carsway.diagnose import simbackend
from carsway.diagnose.simbackend import STEP_COST_MEMBERS, plan_jobs
from carsway.errors import ConvergenceError


def _fake_part(a, lo, hi):
    """Stands in for the batched simulate(): member 2 'derails' whenever it is in the call."""
    if lo <= 2 < hi:
        raise ConvergenceError("wheelset 3 left the track (test)")
    n = hi - lo
    acc = {"carbody_front_y": np.arange(n * 4, dtype=float).reshape(n, 4) + 100 * lo}
    return acc, {"carbody_roll_rad": np.zeros((n, 4))}


def test_a_derailing_member_gets_nan_and_the_others_are_kept(monkeypatch):
    monkeypatch.setattr(simbackend, "_simulate_part", _fake_part)
    res = simbackend.simulate_batch([None] * 5, [50.0] * 5, 10.0, None, [], 0)
    y = res.acc["carbody_front_y"]
    assert y.shape == (5, 4) and res.states["carbody_roll_rad"].shape == (5, 4)
    assert np.all(np.isnan(y[2])) and np.all(np.isfinite(np.delete(y, 2, axis=0)))
    assert y[3, 0] == 300.0      # member 3 simulated on its own (lo = 3)
    assert np.array_equal(res.member(4).accelerations["carbody_front_y"], y[4])


def test_a_batch_where_every_member_fails_says_so(monkeypatch):
    monkeypatch.setattr(simbackend, "_simulate_part", lambda a, lo, hi: (_ for _ in ()).throw(ConvergenceError("x")))
    with pytest.raises(ConvergenceError, match="every member"):
        simbackend.simulate_batch([None] * 2, [50.0, 60.0], 10.0, None, [], 0)


def _covered(batches, jobs):
    """Every vehicle of every batch is in exactly one job."""
    seen = [(g, v) for g, lo, hi in jobs for v in range(lo, hi)]
    return sorted(seen) == [(g, v) for g, (n, _) in enumerate(batches) for v in range(n)]


def test_one_small_batch_stays_whole_and_in_one_job():
    assert plan_jobs([(1, 7)], 2) == [(0, 0, 1)]
    assert plan_jobs([(8, 7)], 1) == [(0, 0, 8)]          # one process: nothing to share


def test_small_batches_run_side_by_side_whole():
    # the finals: three one-vehicle batches of 7 speed bins; cutting cannot help (one vehicle each)
    jobs = plan_jobs([(1, 7), (1, 7), (1, 7)], 2)
    assert sorted(jobs) == [(0, 0, 1), (1, 0, 1), (2, 0, 1)]


def test_a_batch_of_many_vehicles_is_shared_out_in_two():
    # the scan of the benchmark: 53 vehicles in 3 speed bins (159 members, cost 24 + 159)
    batches = [(53, 3)]
    jobs = plan_jobs(batches, 2)
    assert sorted(jobs) == [(0, 0, 27), (0, 27, 53)]
    assert _covered(batches, jobs)
    # 8 vehicles x 7 bins: two shares of 28 members (24 + 28 each) beat one of 56 (24 + 56); four shares do not
    assert sorted(plan_jobs([(8, 7)], 2)) == [(0, 0, 4), (0, 4, 8)]


def test_the_cut_is_made_only_where_it_shortens_the_schedule():
    # a big batch beside a small one: the big one is cut, the schedule is the costliest job first
    batches = [(1, 7), (40, 3)]
    jobs = plan_jobs(batches, 2)
    assert _covered(batches, jobs)
    costs = [STEP_COST_MEMBERS + (hi - lo) * batches[g][1] for g, lo, hi in jobs]
    assert costs == sorted(costs, reverse=True)
    assert len(jobs) == 3


def test_features_are_the_same_in_one_process_or_two(monkeypatch):
    """The batches of a features_many call run whole, side by side (plan_jobs): which process runs a
    batch does not change a number, and only features come back (the members counted once)."""
    from carsway.diagnose.catalogue import catalogue
    from carsway.diagnose.config import DiagnoseConfig
    from carsway.diagnose.predict import Structure
    from carsway.diagnose.sensors import sensor_layout
    from carsway.diagnose.twin import twin_baseline
    from tests.diagnose.diagnose_helpers import plateau_features

    rec = plateau_features(1, hold_s=120.0)
    base = twin_baseline("original")
    lay = sensor_layout(base, list(rec.channels))
    m = next(c for c in catalogue(lay.channels) if c.key == "yaw_damper_unloading")
    th = {f"{m.key}.unloading_velocity_mps": 5e-4, f"{m.key}.c2_ratio": 0.005}   # unloads early: another vehicle
    # three tracks (level factors), the last with two vehicles: three batches, one of 2 x 3 members
    items = [(Structure(), {}), (Structure(), {"track.level": 1.3}), (Structure(), {"track.level": 0.8}),
             (Structure(mechanisms=(m,)), {**th, "track.level": 0.8})]
    out = {}
    for jobs in (1, 2):
        monkeypatch.setattr(simbackend, "N_JOBS", jobs)
        sim = simbackend.SimulationPredictor(base, lay, rec, DiagnoseConfig())
        out[jobs] = sim.features_many(items, segment_s=45.0)
        assert sim.member_seconds == 4 * 3 * 45.0 and sim.n_evals == 4
    for (f1, s1), (f2, s2) in zip(out[1], out[2]):
        assert np.array_equal(f1.psd, f2.psd, equal_nan=True) and np.array_equal(s1, s2)
        assert np.array_equal(f1.sperling, f2.sperling, equal_nan=True)
    # the tracks differ, so the features do (the comparison above is not of equal inputs)
    assert not np.array_equal(out[1][0][0].psd, out[1][1][0].psd, equal_nan=True)
    # each item gets its own vehicle's members: the baseline on the shared track, simulated alone, agrees
    # (to rounding: a batch's size changes numpy's vector loops, ~1e-14)
    alone, _ = sim.features_many([items[2]], segment_s=45.0)[0]
    assert np.allclose(alone.psd, out[2][2][0].psd, rtol=1e-9, equal_nan=True)
    assert not np.allclose(alone.psd, out[2][3][0].psd, rtol=1e-3, equal_nan=True)


@pytest.mark.parametrize("change, what", [({"sim_segment_s": 30.0}, "sim_segment_s is 30 s"),
                                          ({"sim_design_s": 50.0}, "the scan")])
def test_a_simulated_segment_too_short_for_two_welch_segments_is_refused(change, what):
    """10 s settling + 1.5 x 20 s (two half-overlapping Welch segments) = 40 s: a shorter simulated segment
    would have no spectrum (it failed inside the features before), so the settings are refused."""
    from carsway.diagnose.config import DiagnoseConfig
    from carsway.errors import ParameterError

    with pytest.raises(ParameterError, match=what):
        DiagnoseConfig(**change)
    DiagnoseConfig(sim_segment_s=40.0, sim_design_s=40.0 / 0.7)   # just enough
