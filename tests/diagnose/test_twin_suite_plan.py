"""benchmarks/twin_suite.py: a case's batch and track do not depend on how the suite is run."""

import importlib.util
from pathlib import Path

import pytest

SUITE = Path(__file__).resolve().parents[2] / "benchmarks" / "twin_suite.py"


@pytest.fixture(scope="module")
def suite():
    spec = importlib.util.spec_from_file_location("twin_suite", SUITE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _tracks(plan):
    return {f"{k}-{s}": dict(track) for cases, track in plan for k, s, _ in cases}


def test_every_case_is_in_one_batch_of_at_most_batch_cases(suite):
    plan = suite.batch_plan(104, 6000)
    names = [f"{k}-{s}" for cases, _ in plan for k, s, _ in cases]
    assert sorted(names) == sorted(f"{k}-{s}" for k, s, _ in suite.case_list(104, None, 6000))
    assert len(names) == len(set(names)) == 104
    assert all(1 <= len(cases) <= suite.BATCH for cases, _ in plan)
    # the track realisation is the batch's first case's seed; levels and slopes are in the drawn ranges
    for cases, track in plan:
        assert track["seed"] == cases[0][1]
        assert 0.6 <= track["level"] <= 1.8 and -0.3 <= track["slope"] <= 0.3


def test_the_plan_is_a_function_of_the_case_count_and_seed_base_only(suite):
    a, b = _tracks(suite.batch_plan(104, 6000)), _tracks(suite.batch_plan(104, 6000))
    assert a == b


def test_only_takes_kinds_mechanisms_and_case_names(suite):
    full = suite.case_list(104, None, 8000)
    names = [f"{k}-{s}" for k, s, _ in full]
    assert [f"{k}-{s}" for k, s, _ in suite.case_list(104, ["mechanism-8035", "null-8001"], 8000)] == \
        [n for n in names if n in ("mechanism-8035", "null-8001")]
    assert {k for k, _, _ in suite.case_list(104, ["null"], 8000)} == {"null"}
    creep = suite.case_list(104, ["creep_saturation"], 8000)
    assert creep and all(k == "mechanism" and w == "creep_saturation" for k, _, w in creep)
    assert suite.case_list(104, ["mechanism-9999"], 8000) == []


def test_run_simulates_whole_plan_batches_on_their_tracks(suite, monkeypatch, tmp_path):
    """run() with --only, --reverse or cases already done simulates every batch of batch_plan whole, on its
    track: a batch's members share the smallest internal step any of them needs, so a part of a batch can
    give other recordings (measured for mechanism-6033 of the fourth run: up to 0.10 m/s^2 in a bogie channel
    of 0.25 m/s^2 rms, alone against in its batch of 8)."""
    calls = []

    class _Stop(Exception):
        pass

    def fake_simulate(cases, profile, track_seed):
        calls.append(({c["truth"].case: (c["truth"].track["level"], c["truth"].track["slope"]) for c in cases},
                      track_seed))
        raise _Stop

    plan = {frozenset(f"{k}-{s}" for k, s, _ in cases): track for cases, track in suite.batch_plan(104, 6000)}
    monkeypatch.setattr(suite, "simulate_cases", fake_simulate)
    done = tmp_path / "done.csv"
    first = sorted(next(iter(plan)))[0]
    suite.pd.DataFrame({"case": [first]}).to_csv(done, index=False)
    for kwargs in ({"only": ["null"]}, {"reverse": True}, {"only": ["bump_stop", "parameter"], "reverse": True},
                   {"others": [done]}):
        with pytest.raises(_Stop):
            suite.run(104, tmp_path / "rows.csv", resume=False, seed0=6000, **kwargs)
    assert len(calls) == 4
    for members, seed in calls:
        track = plan[frozenset(members)]          # a whole batch of the plan ...
        assert seed == track["seed"]              # ... on its track
        assert all(v == (track["level"], track["slope"]) for v in members.values())
    # --only null simulates the first batch holding a null case, with the batch's other cases
    assert any(n.startswith("null-") for n in calls[0][0]) and len(calls[0][0]) == suite.BATCH
    # the first batch, one case of it done elsewhere: still simulated whole
    assert first in calls[3][0] and len(calls[3][0]) == suite.BATCH


def test_a_rescore_simulates_the_check_only_for_a_name_stored_without_it(suite, monkeypatch):
    """Rules 11 and 12 check every name made by simulation (low confidence too, since stop 21), against
    the MAX_CHALLENGE most influential parameters; rule 13 (stop 22) an unexplained reference, or a
    withdrawn name, with an estimate of the best parameter: a rescore simulates the check where the
    stored one is missing, was made for another name or with other challengers (before stop 21: four,
    names not stored), lacks the estimate where rule 13 reads it, and nowhere else."""
    from types import SimpleNamespace

    import carsway.diagnose.challenge as challenge_mod

    class Simulated(Exception):
        pass

    def no_simulation(*a, **k):
        raise Simulated

    monkeypatch.setattr(challenge_mod, "challenge", no_simulation)
    monkeypatch.setattr(challenge_mod, "retune_check", no_simulation)
    monkeypatch.setattr(challenge_mod, "screen_bins", lambda *a, **k: None)
    monkeypatch.setattr("carsway.diagnose.simbackend.SimulationPredictor", lambda *a, **k: None)
    monkeypatch.setattr("carsway.diagnose.sensors.sensor_layout", lambda *a, **k: None)
    sim_fit = SimpleNamespace(backend="simulation", residuals=SimpleNamespace(valid=True), key="baseline")
    conicity = SimpleNamespace(key="conicity")
    sens = SimpleNamespace(top=lambda n: ["carbody.yaw_inertia_kgm2", "primary.longitudinal_stiffness_npm"][:n])
    named = SimpleNamespace(outcome="mechanism", confidence="high", best=conicity, reasons=())
    low = SimpleNamespace(outcome="mechanism", confidence="low", best=named.best, reasons=())
    unexplained = SimpleNamespace(outcome="unexplained", confidence="n/a", best=sim_fit, reasons=())
    gone = SimpleNamespace(outcome="nothing_missing", confidence="moderate", best=sim_fit,
                           reasons=("withdrawn: conicity was named",))
    fits = SimpleNamespace(outcome="nothing_missing", confidence="high", best=sim_fit, reasons=())
    checked = {"named": "conicity", "names": sens.top(challenge_mod.MAX_CHALLENGE)}
    estimated = {**checked, "estimate": {"parameter": "carbody.yaw_inertia_kgm2"}}

    def diag(decision, verdict):
        return SimpleNamespace(decision={"retuned": None, "candidates": (conicity,), "pairs": (), **decision}
                               if decision else decision, verdict=verdict,
                               recording=SimpleNamespace(channels=()), sensitivity=sens, baseline=None,
                               config=SimpleNamespace(sensors=None))

    for decision, verdict in (
            ({"baseline": sim_fit, "challenge": checked}, named),                # checked when it ran
            ({"baseline": sim_fit, "challenge": checked}, low),
            ({"baseline": sim_fit, "challenge": {**checked, "named": "baseline", "estimate": {}}}, unexplained),
            ({"baseline": sim_fit, "challenge": estimated}, gone),
            ({"baseline": sim_fit}, fits),                                        # within noise: no check
            ({"baseline": sim_fit}, SimpleNamespace(outcome="unexplained", confidence="n/a", best=None,
                                                    reasons=())),
            ({"baseline": SimpleNamespace(backend="spectral")}, named),          # named by the spectral model
            ({}, named)):
        d = diag(decision, verdict)
        assert suite.challenged(d, base=None) is d
    for decision, verdict in (
            ({"baseline": sim_fit}, low),                                         # a low name: checked now
            ({"baseline": sim_fit}, named),
            ({"baseline": sim_fit, "challenge": {"named": "conicity"}}, named),   # stored with four, unnamed
            ({"baseline": sim_fit, "challenge": {**checked, "named": "bump_stop"}}, named),
            ({"baseline": sim_fit}, unexplained),                                 # rule 13, stored before it
            ({"baseline": sim_fit, "challenge": checked}, gone)):                 # withdrawn, no estimate
        with pytest.raises(Simulated):
            suite.challenged(diag(decision, verdict), base=None)


def test_loss_stage_says_where_the_hidden_mechanism_dropped_out(suite):
    from types import SimpleNamespace as NS

    from carsway.diagnose.catalogue import BumpStop, Conicity, CreepSaturation, DamperSeriesStiffness, \
        YawDamperUnloading
    from carsway.diagnose.predict import Structure

    def fit(mech, bic, backend="simulation"):
        return NS(key=mech.key, bic=bic, backend=backend, structure=Structure(mechanisms=(mech,)))

    spectral = [fit(m(), b, "spectral") for m, b in ((DamperSeriesStiffness, 100.0), (Conicity, 110.0),
                                                      (BumpStop, 120.0), (YawDamperUnloading, 130.0),
                                                      (CreepSaturation, 140.0))]
    sim_base = NS(backend="simulation")
    sig = {"amplitude": "flat", "low_band": True, "best_collapse": "frequency"}   # creep last by signature

    def diag(outcome="unexplained", named=(), sims=(), reasons=(), base=sim_base, cands=spectral):
        return NS(verdict=NS(outcome=outcome, named=named, confidence="low", reasons=reasons), candidates=cands,
                  config=None, decision={"baseline": base, "signature": sig, "candidates": sims})

    ss, con = fit(DamperSeriesStiffness(), 90.0), fit(Conicity(), 95.0)
    assert suite.loss_stage("conicity", diag("mechanism", ("conicity",), (ss, con))) == ("named", "low")
    assert suite.loss_stage("aerodynamic_load", diag())[0] == "no candidate fit"
    assert suite.loss_stage("conicity", diag(base=NS(backend="spectral")))[0] == "not simulated"
    assert suite.loss_stage("conicity", diag(base=None))[0] == "not simulated"
    # five vehicle-changing candidates for 4 places (the cap until stop 19, under which the sixth run's
    # diagnoses were made): creep saturation is last on both rankings
    assert suite.loss_stage("creep_saturation", diag(sims=(ss, con)), scan_cap=4)[0] == "not scanned"
    assert suite.loss_stage("bump_stop", diag(sims=(ss, con)), scan_cap=4)[0] == "not refined"
    assert suite.loss_stage("conicity", diag(sims=(ss, con)), scan_cap=4) == \
        ("beaten", "damper_series_stiffness by 5.0 in BIC")
    why = ("best single candidate conicity: ...", "runner-up ...", "no candidate explains the residual",
           "spectral: ...")
    assert suite.loss_stage("conicity", diag(sims=(con,), reasons=why)) == \
        ("refused", "no candidate explains the residual")
