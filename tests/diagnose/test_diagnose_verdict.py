"""The verdict rules: nothing missing, a named mechanism, ambiguity, unexplained - never a confident wrong name."""

from types import SimpleNamespace

import numpy as np
import pytest

from diagnose_helpers import plateau_features

from carsway.diagnose.catalogue import Conicity, YawDamperUnloading
from carsway.diagnose.predict import Structure
from carsway.diagnose.residuals import residual_map
from carsway.diagnose.verdict import decide


def _fit(key_mechs, chi2, n_params, cv, rm):
    n = rm.n_valid
    return SimpleNamespace(structure=Structure(mechanisms=tuple(key_mechs)), key="+".join(m.key for m in key_mechs) or "baseline",
                           chi2=chi2, n_cells=n, n_params=n_params, bic=chi2 + n_params * np.log(n), cv=cv,
                           residuals=rm, theta={}, sd={})


def _maps():
    quiet = residual_map(plateau_features(21), plateau_features(22), floor_db=0.5)
    loud = residual_map(plateau_features(23, extra_db=10.0), plateau_features(24), floor_db=0.5)
    return quiet, loud


def test_nothing_missing_when_the_baseline_fits():
    quiet, _ = _maps()
    v = decide(_fit((), 0.8 * quiet.n_valid, 2, 1.0, quiet), None, [])
    assert v.outcome == "nothing_missing" and v.named == ()
    # a re-tune's moves are not reported when the file's values fit (twin parameter-5030, rule 1)
    moved = ({"parameter": "contact.reference_amplitude_m", "file_value": 0.0055, "fitted_value": 0.0046, "sd": 1e-4},)
    v = decide(_fit((), 0.8 * quiet.n_valid, 2, 1.0, quiet), None, [], mis_set=moved)
    assert v.outcome == "nothing_missing" and v.mis_set == () and "mis-set" not in v.headline


def test_a_clear_winner_is_named_and_a_tie_is_not_confident():
    quiet, loud = _maps()
    base = _fit((), 3 * loud.n_valid, 2, 3.0, loud)
    good = _fit((YawDamperUnloading(),), quiet.n_valid, 4, 1.0, quiet)
    other = _fit((Conicity(),), 2 * quiet.n_valid, 4, 2.0, loud)
    v = decide(base, None, [good, other])
    assert v.outcome == "mechanism" and v.named == ("yaw_damper_unloading",) and v.confidence in ("high", "moderate")
    twin = _fit((Conicity(),), quiet.n_valid + 2.0, 4, 1.0, quiet)
    v = decide(base, None, [good, twin])
    assert v.outcome == "mechanism" and v.confidence == "low" and "either" in v.headline


def test_unexplained_when_no_candidate_reaches_the_noise():
    _, loud = _maps()
    base = _fit((), 3 * loud.n_valid, 2, 3.0, loud)
    partial = _fit((YawDamperUnloading(),), 2.5 * loud.n_valid, 4, 2.5, loud)
    v = decide(base, None, [partial])
    assert v.outcome == "unexplained" and v.named == ()
    assert "unexplained residual at" in v.headline and "km/h" in v.headline


def test_a_mechanism_fitted_at_the_edge_of_its_range_is_named_with_low_confidence():
    """Rule 4 (verdict.py): the creep-saturation fit of benchmarks/bench_diagnose.py needed friction 0.06
    (range 0.05-0.6) to imitate unloading yaw dampers; such a fit keeps its name, not its confidence."""
    from carsway.diagnose.catalogue import CreepSaturation
    from carsway.diagnose.verdict import at_edge

    quiet, loud = _maps()
    base = _fit((), 3 * loud.n_valid, 2, 3.0, loud)
    stretched = _fit((CreepSaturation(),), quiet.n_valid, 4, 1.0, quiet)
    stretched.theta = {"creep_saturation.creep_scale": 1.1, "creep_saturation.friction": 0.06}
    v = decide(base, None, [stretched])
    assert v.outcome == "mechanism" and v.confidence == "low" and "edge of its range" in v.headline
    assert any("friction = 0.06" in r for r in v.reasons)
    stretched.theta = {"creep_saturation.creep_scale": 0.5, "creep_saturation.friction": 0.2}
    assert at_edge(stretched) == []
    assert decide(base, None, [stretched]).confidence == "high"


def test_a_mechanism_that_only_re_sets_file_parameters_is_reported_as_mis_set():
    """Rule 4 (verdict.py): twin null-1002 of benchmarks/twin_suite.py (the baseline with its parameters
    moved by up to 0.4 stated uncertainties) was named 'conicity' with high confidence for a fit of conicity
    0.0243 where the file says 0.021 +- 10 % (1.5 uncertainties) - a mis-set parameter, not new physics.
    Unloading yaw dampers on a linear-damper file (c2 from c1 to 10 % of it, 3.3 uncertainties) stay named."""
    from pathlib import Path

    from carsway.model.param_files import load_vehicle

    params = load_vehicle(Path(__file__).resolve().parents[1] / "data" / "diagnose" / "baseline.toml")
    quiet, loud = _maps()
    base = _fit((), 3 * loud.n_valid, 2, 3.0, loud)
    con = _fit((Conicity(),), quiet.n_valid, 4, 1.0, quiet)
    con.theta = {"conicity.conicity": 0.0243, "conicity.reference_ratio": 6.69}
    v = decide(base, None, [con], params=params)
    assert v.outcome == "nothing_missing" and v.named == () and "contact.conicity" in v.headline
    assert [m["parameter"] for m in v.mis_set] == ["contact.conicity"]
    assert decide(base, None, [con]).outcome == "mechanism"        # without the file the rule cannot apply
    unl = _fit((YawDamperUnloading(),), quiet.n_valid, 4, 1.0, quiet)
    unl.theta = {"yaw_damper_unloading.unloading_velocity_mps": 0.003, "yaw_damper_unloading.c2_ratio": 0.1}
    v = decide(base, None, [unl], params=params)
    assert v.outcome == "mechanism" and v.named == ("yaw_damper_unloading",)


def test_beside_a_named_mechanism_the_mis_set_parameters_are_its_own():
    """Rule 9 (verdict.py): on the sim-retune branch the suite's mechanism-5077 (a flexible mode) got
    creep.reduction 'mis-set' from the simulated re-tune that the mode then beat; with the mode named only
    its own fit's count."""
    from pathlib import Path

    from carsway.diagnose.catalogue import by_key
    from carsway.model.param_files import load_vehicle

    params = load_vehicle(Path(__file__).resolve().parents[1] / "data" / "diagnose" / "baseline.toml")
    quiet, loud = _maps()
    base = _fit((), 3 * loud.n_valid, 2, 3.0, loud)
    flex = _fit((by_key("flexible_mode"),), quiet.n_valid, 5, 1.0, quiet)
    flex.theta = {"flexible_mode.freq_hz": 9.2, "flexible_mode.zeta": 0.03, "flexible_mode.gain": 0.4}
    by_retune = ({"parameter": "creep.reduction", "file_value": 0.5, "fitted_value": 0.65, "sd": 0.02},)
    v = decide(base, None, [flex], mis_set=by_retune, params=params)
    assert v.outcome == "mechanism" and v.mis_set == ()
    # a parameter the named structure re-tuned itself, by more than its uncertainty, is reported
    y0 = params.get("carbody.yaw_inertia_kgm2")
    flex.theta = {**flex.theta, "retune.carbody.yaw_inertia_kgm2": 1.3 * y0}
    flex.sd = {"retune.carbody.yaw_inertia_kgm2": 0.02 * y0}
    v = decide(base, None, [flex], mis_set=by_retune, params=params)
    assert [m["parameter"] for m in v.mis_set] == ["carbody.yaw_inertia_kgm2"]
    assert decide(base, None, [flex], mis_set=by_retune).mis_set == by_retune   # without the file: as given


def test_a_pair_without_a_held_out_score_is_not_named():
    # rule 6: the best single does not explain, the pair does; without a held-out score (the simulation's
    # pair: the singles' values combined) it is not named (third run: 5 such names at low confidence,
    # 3 of them on null or parameter-only cases, none fully right) and the single's rules go on
    from carsway.diagnose.catalogue import BumpStop

    quiet, loud = _maps()
    base = _fit((), 3 * loud.n_valid, 2, 3.0, loud)
    single = _fit((YawDamperUnloading(),), 2.5 * loud.n_valid, 4, 2.5, loud)
    pair = _fit((YawDamperUnloading(), BumpStop()), quiet.n_valid, 6, float("nan"), quiet)
    v = decide(base, None, [single], [pair])
    assert v.outcome == "unexplained" and v.named == ()
    assert any("held-out" in r and "not named" in r for r in v.reasons)
    # a pair with a held-out score better than the single's is named with moderate confidence
    scored = _fit((YawDamperUnloading(), BumpStop()), quiet.n_valid, 6, 1.0, quiet)
    assert decide(base, None, [single], [scored]).confidence == "moderate"


def test_a_clear_best_that_removes_most_of_the_misfit_is_named_in_part_with_low_confidence():
    # rule 7: the best removes 70 % of the excess chi^2 and leaves a third of the findings - more than
    # rule 2 allows, so it does not "explain", but it is the clear best: named in part, low confidence
    from dataclasses import replace

    from carsway.diagnose.catalogue import BumpStop
    from carsway.diagnose.verdict import PARTIAL_FRACTION, removed_share

    _, quiet = _maps()
    n = quiet.n_valid
    cells = np.flatnonzero(quiet.valid.ravel())

    def with_findings(k):
        m = np.zeros(quiet.valid.size, bool)
        m[cells[:k]] = True
        return replace(quiet, significant=m.reshape(quiet.valid.shape))

    loud, partial_map = with_findings(9), with_findings(3)
    base = _fit((), 3 * n, 6, 3.0, loud)                       # excess 2n
    best = _fit((YawDamperUnloading(),), n + 0.6 * n, 8, 2.0, partial_map)   # excess 0.6 n: 2/3 removed
    other = _fit((BumpStop(),), 2.8 * n, 8, 2.9, loud)
    v = decide(base, None, [best, other])
    assert v.outcome == "mechanism" and v.named == ("yaw_damper_unloading",) and v.confidence == "low"
    share = removed_share(best, base)
    assert 0.6 < share < 0.7 and f"{100 * share:.0f} %" in v.headline
    assert "in part" in v.headline and "remains" in v.headline
    # removing less than PARTIAL_FRACTION is not enough
    weak = _fit((YawDamperUnloading(),), n + (1 - PARTIAL_FRACTION + 0.1) * 2 * n, 8, 2.0, partial_map)
    assert decide(base, None, [weak, other]).outcome == "unexplained"
    # nor is a best that leaves most findings in place
    v = decide(base, None, [_fit((YawDamperUnloading(),), 1.6 * n, 8, 2.0, loud), other])
    assert v.outcome == "unexplained"


def test_a_mechanism_whose_signature_the_residual_lacks_is_named_with_low_confidence():
    # rule 8: conicity's signature is in the bogie channels; a residual in the carbody channels alone
    # (the suite's broken anti-roll bar, fitted within noise by a conicity) keeps the name, not the confidence
    quiet, loud = _maps()
    base = _fit((), 3 * loud.n_valid, 6, 3.0, loud)
    good = _fit((Conicity(),), quiet.n_valid, 8, 1.0, quiet)
    other = _fit((YawDamperUnloading(),), 2 * quiet.n_valid, 8, 2.0, loud)
    carbody_only = {"any": True, "bodies": ["carbody"], "low_band": True, "best_collapse": "none", "amplitude": "flat"}
    with_bogie = dict(carbody_only, bodies=["bogie", "carbody"], best_collapse="wavelength")
    assert Conicity().plausibility(carbody_only) < 0.4 <= Conicity().plausibility(with_bogie)
    v = decide(base, None, [good, other], signature=carbody_only)
    assert v.named == ("conicity",) and v.confidence == "low" and "signature" in v.headline
    assert any("signature" in r for r in v.reasons)
    assert decide(base, None, [good, other], signature=with_bogie).confidence in ("high", "moderate")
    assert decide(base, None, [good, other]).confidence in ("high", "moderate")   # no signature given: no rule 8


def test_a_name_only_the_simulation_needs_gets_low_confidence():
    """Rule 10 (verdict.py): the fourth suite run's parameter-6030 (carbody yaw inertia 15 % high) was named
    "conicity", high, by the simulation, where the spectral model found conicity 41 worse in BIC than its
    re-tuned baseline.  The name stays; the confidence is low.  A small positive gain (the README's unloading
    twin: 8.7 on one machine, above 10 on another) is left to rule 11."""
    from carsway.diagnose.verdict import SPECTRAL_GAIN_MIN, spectral_gain

    quiet, loud = _maps()
    base = _fit((), 3 * loud.n_valid, 2, 3.0, loud)
    good = _fit((YawDamperUnloading(),), quiet.n_valid, 4, 1.0, quiet)
    assert decide(base, None, [good]).confidence == "high"
    assert SPECTRAL_GAIN_MIN == 0.0
    for gain in (-41.3, -1.0, 0.0):   # -41.3: the fourth run's parameter-6030
        v = decide(base, None, [good], spectral_gain=gain)
        assert v.outcome == "mechanism" and v.named == ("yaw_damper_unloading",) and v.confidence == "low"
        assert "only the simulation needs it" in v.headline and any("spectral model" in r for r in v.reasons)
    for gain in (0.1, 2.8, 8.7, 724.4, float("nan"), None):  # 2.8: mechanism-6050; 724.4: mechanism-5033
        assert decide(base, None, [good], spectral_gain=gain).confidence == "high"
    # the spectral stage's gain: its reference is the better of baseline and re-tuned baseline
    retuned = _fit((), 2 * loud.n_valid, 6, 2.0, loud)
    assert spectral_gain(base, retuned, [good]) == retuned.bic - good.bic
    assert spectral_gain(base, None, [good]) == base.bic - good.bic
    assert np.isnan(spectral_gain(base, retuned, []))
    # a spectral stage that fits within noise needs no mechanism: gain 0
    assert spectral_gain(_fit((), 0.8 * quiet.n_valid, 2, 1.0, quiet), None, [good]) == 0.0
    assert spectral_gain(base, _fit((), 0.8 * quiet.n_valid, 6, 1.0, quiet), [good]) == 0.0


def test_a_name_a_simulated_re_tune_matches_on_a_second_track_gets_low_confidence():
    """Rule 11 (verdict.py, carsway.diagnose.challenge): the fourth suite run's parameter-6025 (carbody yaw
    inertia 17 % high) was named "conicity", high; simulated again on track seed 1 beside the reference with
    the yaw inertia moved by +2 stated uncertainties, the challenger was 335.5 lower in BIC than the name
    (the stored diagnosis, benchmarks/twin_suite.py --rescore).  The name stays; the confidence is low."""
    from carsway.diagnose.verdict import DELTA_BIC_NAME

    quiet, loud = _maps()
    base = _fit((), 3 * loud.n_valid, 2, 3.0, loud)
    good = _fit((YawDamperUnloading(),), quiet.n_valid, 4, 1.0, quiet)

    def check(gain, margin, named="yaw_damper_unloading"):
        return {"named": named, "gain": gain, "margin": margin, "parameter": "carbody.yaw_inertia_kgm2",
                "x": 2.0, "seed": 1, "items": 18}

    # a challenger better by less than DELTA_BIC_NAME: the name stays, low (more: rule 12 withdraws it)
    v = decide(base, None, [good], challenge=check(81.9, -(DELTA_BIC_NAME - 0.1)))
    assert v.named == ("yaw_damper_unloading",) and v.confidence == "low"
    assert "re-tune fits about as well" in v.headline
    assert any("carbody.yaw_inertia_kgm2 by +2 stated uncertainties fits better" in r for r in v.reasons)
    v = decide(base, None, [good], challenge=check(81.9, DELTA_BIC_NAME - 0.1))
    assert v.confidence == "low" and any("about as well" in r for r in v.reasons)
    # the gain on the reference must hold on the second track too
    v = decide(base, None, [good], challenge=check(DELTA_BIC_NAME - 0.1, float("nan")))
    assert v.confidence == "low" and "not confirmed on a second track realisation" in v.headline
    # held on both counts; a check made for another name, or none, changes nothing
    for ch in (check(DELTA_BIC_NAME, DELTA_BIC_NAME), check(99.4, float("nan")), check(1.0, -5.0, "conicity"),
               None, {}):
        assert decide(base, None, [good], challenge=ch).confidence == "high"
    # a low-confidence name is not made lower, nor given a second reason
    tie = _fit((Conicity(),), quiet.n_valid + 2.0, 4, 1.0, quiet)
    low = decide(base, None, [good, tie])
    assert decide(base, None, [good, tie], challenge=check(1.0, -5.0)).reasons == low.reasons


def test_a_name_a_simulated_re_tune_beats_on_a_second_track_is_withdrawn():
    """Rule 12 (verdict.py): the seventh suite run's null-9013 (nothing hidden; its truth had the primary
    longitudinal stiffness 40 % low, within the stated 50 %) was named "conicity" at low confidence; on the
    second track the stiffness at -1 stated uncertainty had chi^2 160.8 against the name's 423.0 on 336
    cells (BIC 285.5 lower; benchmarks/challenge_stored.py on the stored diagnosis).  At any confidence the name is
    withdrawn: "nothing is missing" where that challenger fits within noise, "unexplained" where not; the
    challenger is named in the headline, no parameter is reported mis-set."""
    from carsway.diagnose.verdict import DELTA_BIC_NAME

    quiet, loud = _maps()
    base = _fit((), 3 * loud.n_valid, 2, 3.0, loud)
    good = _fit((YawDamperUnloading(),), quiet.n_valid, 4, 1.0, quiet)
    tie = _fit((Conicity(),), quiet.n_valid + 2.0, 4, 1.0, quiet)

    def check(margin, within, named="yaw_damper_unloading"):
        return {"named": named, "gain": 103.6, "margin": margin, "parameter": "primary.longitudinal_stiffness_npm",
                "x": -1.0, "seed": 1, "items": 34, "challenger_within_noise": within}

    for cands in ([good], [good, tie]):            # a confident name and a low one ("either ... or ...")
        v = decide(base, None, cands, challenge=check(-285.5, True))
        assert v.outcome == "nothing_missing" and v.named == () and v.mis_set == () and v.confidence == "moderate"
        assert "re-tuning primary.longitudinal_stiffness_npm by -1 stated uncertainties" in v.headline
        assert v.best is base and any(r.startswith("withdrawn: yaw_damper_unloading") for r in v.reasons)
        v = decide(base, None, cands, challenge=check(-285.5, False))
        assert v.outcome == "unexplained" and v.named == () and v.headline.startswith("unexplained residual")
        assert "fits better than any mechanism" in v.headline
    # a challenger at the end of the re-tune's range (two stated uncertainties): nothing missing, low (the
    # seventh run's mechanism-9066, a true conicity 0.0377, was withdrawn for creep.reduction at +2 u)
    v = decide(base, None, [good], challenge={**check(-16.5, True), "x": 2.0})
    assert v.outcome == "nothing_missing" and v.confidence == "low" and "end of the re-tune's range" in v.headline
    # exactly DELTA_BIC_NAME better withdraws; less does not (rule 11: low); a check of another name is no check
    assert decide(base, None, [good], challenge=check(-DELTA_BIC_NAME, False)).outcome == "unexplained"
    v = decide(base, None, [good], challenge=check(-(DELTA_BIC_NAME - 0.1), True))
    assert v.outcome == "mechanism" and v.confidence == "low"
    v = decide(base, None, [good], challenge=check(-285.5, True, named="conicity"))
    assert v.outcome == "mechanism" and v.confidence == "high"
    # the check is wanted for every name now, low confidence too
    from carsway.diagnose.verdict import challenge_wanted

    assert challenge_wanted(decide(base, None, [good, tie]))
    fits = _fit((), quiet.n_valid, 2, 1.0, quiet)
    assert decide(fits, None, [good]).outcome == "nothing_missing" and not challenge_wanted(decide(fits, None, [good]))


def test_a_withdrawn_name_leaves_the_re_tune_that_fits_in_the_improved_file():
    """Rule 12's "nothing is missing: re-tuning X ... fits": the improved vehicle file carries X at the
    challenger's value, so that `carsway simulate` runs the vehicle that fitted; without the withdrawal,
    or where the challenger did not fit within noise, the file is the final fit's alone."""
    from carsway.diagnose.diagnosis import _improved_vehicle
    from carsway.diagnose.twin import twin_baseline

    params = twin_baseline("original")
    d = "primary.longitudinal_stiffness_npm"
    value = params.get(d) / 1.5                      # -1 stated uncertainty (50 %) on the (1 + u)^x scale
    ch = {"named": "conicity", "parameter": d, "x": -1.0, "value": value, "challenger_within_noise": True}
    final = SimpleNamespace(theta={"track.level": 1.0}, structure=Structure())
    withdrawn = SimpleNamespace(outcome="nothing_missing", headline="nothing is missing: re-tuning ...",
                                reasons=("best single candidate conicity: ...", "withdrawn: conicity was named"))
    notes = []
    p = _improved_vehicle(params, final, withdrawn, notes, ch)
    assert p.get(d) == value and any("re-tunes primary.longitudinal_stiffness_npm by -1" in n for n in notes)
    # rule 13's "nothing is missing, but X is mis-set": the file carries the grid point that fitted
    retuned = SimpleNamespace(outcome="nothing_missing", headline="nothing is missing, but ... is mis-set",
                              reasons=("re-tuned by simulation: on a second track ...",))
    notes = []
    assert _improved_vehicle(params, final, retuned, notes, ch).get(d) == value
    assert any("verdict rule 13" in n for n in notes)
    for verdict, check in ((withdrawn, {**ch, "challenger_within_noise": False}),
                           (SimpleNamespace(outcome="nothing_missing", headline="nothing is missing", reasons=()), ch)):
        assert _improved_vehicle(params, final, verdict, [], check).get(d) == params.get(d)


def _retune_check(base, gain, gain2, within, x_est, sd_x=0.1, at_end=False, x=2.0):
    """A second-track check of an unexplained reference (carsway.diagnose.challenge.challenge) with rule 13's
    estimate: primary.longitudinal_stiffness_npm best, creep.reduction the best other parameter."""
    from carsway.diagnose.twin import twin_baseline

    params = twin_baseline("original")
    d = "primary.longitudinal_stiffness_npm"
    v0, u = params.get(d), params.uncertainty(d)
    value = v0 * (1.0 + u) ** x_est
    return params, {"named": base.key, "gain": 0.0, "margin": -gain, "parameter": d, "x": x,
                    "value": v0 * (1.0 + u) ** x, "reference_bic": base.bic, "challenger_bic": base.bic - gain,
                    "challenger_within_noise": within, "seed": 1, "items": 34,
                    "runner_up": {"parameter": "creep.reduction", "x": -2.0, "bic": base.bic - gain2},
                    "estimate": {"parameter": d, "x": x_est, "value": value, "sd_x": sd_x,
                                 "sd": value * np.log1p(u) * sd_x, "at_end": at_end}}


def test_a_simulated_re_tune_that_alone_fits_names_the_mis_set_parameter():
    """Rule 13 (verdict.py): the seventh suite run's parameter-9017 (the primary longitudinal stiffness
    1.5 stated uncertainties high) was "unexplained"; on the second track the stiffness at +2 u was 1183.5
    lower in BIC than the reference and within noise, the best other parameter (creep.reduction -2 u)
    555.7 lower (benchmarks/challenge_stored.py on the stored diagnosis).  The stiffness is reported
    mis-set, at the estimate between grid points."""
    from carsway.diagnose.verdict import DELTA_BIC_NAME, MISSET_DISTINCT_SHARE

    _, loud = _maps()
    base = _fit((), 3 * loud.n_valid, 2, 3.0, loud)
    partial = _fit((YawDamperUnloading(),), 2.5 * loud.n_valid, 4, 2.5, loud)
    assert decide(base, None, [partial]).outcome == "unexplained"
    params, ch = _retune_check(base, 1183.5, 555.7, True, 1.72)
    v = decide(base, None, [partial], params=params, challenge=ch)
    assert v.outcome == "nothing_missing" and v.confidence == "moderate" and v.named == () and v.best is base
    assert [m["parameter"] for m in v.mis_set] == ["primary.longitudinal_stiffness_npm"]
    assert v.mis_set[0]["fitted_value"] == pytest.approx(ch["estimate"]["value"])
    assert "primary.longitudinal_stiffness_npm is mis-set in the vehicle file" in v.headline
    assert "+1.72 +- 0.10 stated uncertainties" in v.headline
    assert any(r.startswith("re-tuned by simulation: ") for r in v.reasons)
    # within its stated uncertainty, or not two standard deviations from the file: a re-tune, nothing mis-set
    for x_est, sd_x, why in ((0.8, 0.1, "within its stated uncertainty"), (1.5, 1.0, "not two standard deviations"),
                             (1.79, float("nan"), "too few speed bins")):   # nan: the ninth run's parameter-10031
        v = decide(base, None, [partial], params=params, challenge=_retune_check(base, 1183.5, 555.7, True, x_est,
                                                                                  sd_x)[1])
        assert v.outcome == "nothing_missing" and v.mis_set == () and v.headline.startswith(
            "nothing is missing: re-tuning primary.longitudinal_stiffness_npm") and why in v.headline
    # the estimate at the end of the grid: low
    v = decide(base, None, [partial], params=params, challenge=_retune_check(base, 164.7, 77.5, True, 2.0,
                                                                              at_end=True)[1])
    assert v.outcome == "nothing_missing" and v.confidence == "low" and "end of the re-tune's range" in v.headline
    # another parameter close behind (the seventh run's null-9015: 1964.1 and 1919.3): nothing mis-set, low
    v = decide(base, None, [partial], params=params, challenge=_retune_check(base, 1964.1, 1919.3, True, -1.5,
                                                                              x=-1.0)[1])
    assert v.outcome == "nothing_missing" and v.confidence == "low" and v.mis_set == ()
    assert "creep.reduction does nearly as well" in v.headline
    # distinct is max(DELTA_BIC_NAME, share * gain) ahead of the other parameter
    gain = 1000.0
    edge = gain - MISSET_DISTINCT_SHARE * gain
    for gain2, distinct in ((edge, True), (edge + 0.1, False)):
        v = decide(base, None, [partial], params=params, challenge=_retune_check(base, gain, gain2, True, 1.72)[1])
        assert (v.mis_set != ()) is distinct
    v = decide(base, None, [partial], params=params, challenge=_retune_check(base, 30.0, 30.0 - DELTA_BIC_NAME + 0.1,
                                                                              True, 1.72)[1])
    assert v.mis_set == ()
    # not within noise: still unexplained, the parameter that reduces it most in the headline, nothing mis-set
    v = decide(base, None, [partial], params=params, challenge=_retune_check(base, 870.5, 458.9, False, -2.0,
                                                                              at_end=True, x=-2.0)[1])
    assert v.outcome == "unexplained" and v.mis_set == ()
    assert v.headline.startswith("unexplained residual") and "reduces it most (BIC 870.5 lower)" in v.headline
    # too small a gain, no estimate (a check stored before rule 13), or no vehicle: rule 13 does not apply
    plain = decide(base, None, [partial])
    for check, p in ((_retune_check(base, DELTA_BIC_NAME - 0.1, 0.0, True, 1.72)[1], params),
                     ({**ch, "estimate": None}, params), (ch, None)):
        v = decide(base, None, [partial], params=p, challenge=check)
        assert (v.outcome, v.headline, v.mis_set) == (plain.outcome, plain.headline, plain.mis_set)


def test_rule_13_leaves_names_alone_and_adds_to_a_withdrawal():
    """A named mechanism is rules 11 and 12's; a name rule 12 withdrew for a re-tune within noise gets the
    mis-set parameter where the re-tune points at one alone."""
    _, loud = _maps()
    quiet, _ = _maps()
    base = _fit((), 3 * loud.n_valid, 2, 3.0, loud)
    good = _fit((YawDamperUnloading(),), quiet.n_valid, 4, 1.0, quiet)
    good.theta = {"yaw_damper_unloading.unloading_velocity_mps": 0.004, "yaw_damper_unloading.c2_ratio": 0.01}
    params, ch = _retune_check(base, 1183.5, 555.7, True, 1.72)
    named = {**ch, "named": "yaw_damper_unloading", "gain": 1500.0, "margin": 50.0}
    v = decide(base, None, [good], params=params, challenge=named)
    assert v.outcome == "mechanism" and v.confidence == "high" and v.mis_set == ()
    beaten = {**named, "margin": -200.0}
    v = decide(base, None, [good], params=params, challenge=beaten)
    assert v.outcome == "nothing_missing" and [m["parameter"] for m in v.mis_set] == [ch["parameter"]]
    assert any(r.startswith("withdrawn: ") for r in v.reasons) and any(r.startswith("re-tuned by simulation")
                                                                        for r in v.reasons)
    # withdrawn as unexplained: rule 12's headline names the challenger already
    v12 = decide(base, None, [good], params=params, challenge={**beaten, "challenger_within_noise": False})
    assert v12.outcome == "unexplained" and v12.headline.count(ch["parameter"]) == 1


def test_a_mechanism_that_moves_file_parameters_within_one_uncertainty_calls_nothing_mis_set():
    """Rule 4 (verdict.py) with the mis-set criterion of retune.mis_set and rule 13 (more than one stated
    uncertainty): the seventh twin run's null-9013 (nothing hidden; five parameters jittered within 0.6 u)
    was re-run at stop 23 as 'nothing is missing, but yaw_damper.series_stiffness_npm is mis-set' for a
    series stiffness of 7.077e7 N/m where the file says 6e7 +- 50 % (0.4 uncertainties)."""
    from pathlib import Path

    from carsway.diagnose.catalogue import DamperSeriesStiffness
    from carsway.model.param_files import load_vehicle

    params = load_vehicle(Path(__file__).resolve().parents[1] / "data" / "diagnose" / "baseline.toml")
    quiet, loud = _maps()
    base = _fit((), 3 * loud.n_valid, 2, 3.0, loud)
    ser = _fit((DamperSeriesStiffness(),), quiet.n_valid, 4, 1.0, quiet)
    k0 = params.get("yaw_damper.series_stiffness_npm")
    u = params.uncertainty("yaw_damper.series_stiffness_npm")
    ser.theta = {"damper_series_stiffness.series_stiffness_npm": k0 * (1 + u) ** 0.4}
    v = decide(base, None, [ser], params=params)
    assert v.outcome == "nothing_missing" and v.named == () and v.mis_set == ()
    assert "within the file's stated uncertainty" in v.headline and "mis-set" not in v.headline
    assert "0.4 stated uncertainties" in v.headline
    # beyond one uncertainty it is mis-set
    ser.theta = {"damper_series_stiffness.series_stiffness_npm": k0 * (1 + u) ** 1.5}
    v = decide(base, None, [ser], params=params)
    assert [m["parameter"] for m in v.mis_set] == ["yaw_damper.series_stiffness_npm"] and "mis-set" in v.headline


def test_a_mis_set_call_from_a_fit_alone_has_low_confidence():
    """Rule 14 (verdict.py): "nothing is missing, but X is mis-set" from rule 1 (the re-tuned baseline within
    noise) or rule 4 (a candidate that only re-sets file parameters) is not checked against a mechanism with
    the same effect. The tenth twin run's mechanism-11034 (a conicity of 0.049 where the file says
    0.021) got "... contact.reference_amplitude_m, creep.reduction are mis-set", high, from rule 1; the
    seventh run's mechanism-9064 (yaw-damper unloading) "... creep.reduction ... mis-set", moderate, from
    rule 4 (creep saturation 1.1 and 2.0 stated uncertainties from the file)."""
    from pathlib import Path

    from carsway.diagnose.catalogue import DamperSeriesStiffness
    from carsway.model.param_files import load_vehicle

    params = load_vehicle(Path(__file__).resolve().parents[1] / "data" / "diagnose" / "baseline.toml")
    quiet, loud = _maps()
    base = _fit((), 3 * loud.n_valid, 2, 3.0, loud)
    retuned = _fit((), 0.8 * quiet.n_valid, 6, 1.0, quiet)
    moved = ({"parameter": "contact.reference_amplitude_m", "file_value": 0.0055, "fitted_value": 0.0039, "sd": 3e-4,
              "change": -0.29, "stated_uncertainty": 0.2},)
    v = decide(base, retuned, [], mis_set=moved)
    assert v.outcome == "nothing_missing" and "is mis-set" in v.headline and v.confidence == "low"
    assert v.headline.endswith("(not checked against a mechanism with the same effect)")
    assert any("not checked against a mechanism" in r for r in v.reasons)
    assert decide(base, retuned, []).confidence == "high"      # re-tuned within its uncertainty: nothing mis-set
    # rule 4 beyond one stated uncertainty: low, where the name would have been high
    ser = _fit((DamperSeriesStiffness(),), quiet.n_valid, 4, 1.0, quiet)
    k0, u = params.get("yaw_damper.series_stiffness_npm"), params.uncertainty("yaw_damper.series_stiffness_npm")
    ser.theta = {"damper_series_stiffness.series_stiffness_npm": k0 * (1 + u) ** 1.5}
    assert decide(base, None, [ser]).confidence == "high"     # without the file: a name, high
    v = decide(base, None, [ser], params=params)
    assert v.outcome == "nothing_missing" and v.mis_set and v.confidence == "low"
    assert "mis-set in the vehicle file (not checked against a mechanism" in v.headline
    # within one uncertainty: the name's confidence, at most moderate - never raised (a rule-7 low stays low)
    ser.theta = {"damper_series_stiffness.series_stiffness_npm": k0 * (1 + u) ** 0.4}
    v = decide(base, None, [ser], params=params)
    assert v.outcome == "nothing_missing" and not v.mis_set and v.confidence == "moderate"


def test_at_most_lowers_and_never_raises():
    from carsway.diagnose.verdict import at_most

    assert at_most("high", "moderate") == "moderate" and at_most("low", "moderate") == "low"
    assert at_most("moderate", "high") == "moderate" and at_most("n/a", "moderate") == "n/a"


def test_beside_an_unexplained_residual_nothing_is_called_mis_set():
    """Rule 15 (verdict.py): the re-tune's moves that did not remove the residual compensate for what is
    missing; the seventh twin run's mechanism-9069 (a flexible mode) was "unexplained" with
    creep.reduction listed mis-set. They are kept as ``moved``, in the reasons, and the summary says so."""
    from carsway.report.diagnose_report import MOVED, summary_lines

    _, loud = _maps()
    base = _fit((), 3 * loud.n_valid, 2, 3.0, loud)
    retuned = _fit((), 2.9 * loud.n_valid, 6, 2.9, loud)
    moved = ({"parameter": "creep.reduction", "file_value": 0.665, "fitted_value": 0.45, "sd": 0.02,
              "change": -0.32, "stated_uncertainty": 0.3},)
    v = decide(base, retuned, [_fit((YawDamperUnloading(),), 2.8 * loud.n_valid, 8, 2.8, loud)], mis_set=moved)
    assert v.outcome == "unexplained" and v.mis_set == () and v.moved == moved
    assert any("creep.reduction 0.665 -> 0.45" in r and "not called mis-set" in r for r in v.reasons)
    d = {"headline": v.headline, "confidence": v.confidence, **v.to_dict()}
    lines = summary_lines(d)
    assert not any("mis-set:" in s for s in lines)
    assert f"  {MOVED}creep.reduction 0.665 -> 0.45" in lines


def test_a_re_tune_that_fits_only_beyond_its_uncertainty_leaves_the_candidates_to_speak():
    """Rule 14 (verdict.py): the tenth twin run's mechanism-11034 hid a conicity of 0.049 (the file: 0.021).
    Its simulated re-tuned baseline fitted within noise by moving the contact reference amplitude and the
    creep reduction 1.85 and 1.5 stated uncertainties (BIC 349.8 on 336 cells), and the verdict stopped
    there: "nothing is missing, but ... are mis-set", high. The simulated conicity candidate was within
    noise too, at BIC 180.7. Where a candidate is DELTA_BIC_NAME better and explains, it is judged (and
    named if the rules name it); a candidate that does not do far better leaves the mis-set call."""
    from carsway.diagnose.verdict import DELTA_BIC_NAME

    quiet, loud = _maps()
    n = quiet.n_valid
    base = _fit((), 3 * loud.n_valid, 2, 3.0, loud)
    retuned = _fit((), 0.8 * n, 6, float("nan"), quiet)
    moved = ({"parameter": "contact.reference_amplitude_m", "file_value": 0.0055, "fitted_value": 0.0039, "sd": 3e-4,
              "change": -0.29, "stated_uncertainty": 0.2},)
    con = _fit((Conicity(),), 0.8 * n - 170.0, 7, float("nan"), quiet)
    other = _fit((YawDamperUnloading(),), 0.8 * n, 8, float("nan"), quiet)
    v = decide(base, retuned, [con, other], mis_set=moved)
    assert v.outcome == "mechanism" and v.named == ("conicity",)
    assert any("the candidates are judged (rule 14)" in r for r in v.reasons)
    # not far enough ahead: the re-tune's low-confidence mis-set call stays
    con.chi2 = 0.8 * n - 4.0 * np.log(n) + 5.0
    con.bic = con.chi2 + 7 * np.log(n)
    assert retuned.bic - con.bic < DELTA_BIC_NAME
    v = decide(base, retuned, [con, other], mis_set=moved)
    assert v.outcome == "nothing_missing" and v.confidence == "low" and v.mis_set == moved
    # within its uncertainty the re-tune ends the diagnosis whatever the candidates do (rule 1)
    con.chi2, con.bic = 0.8 * n - 170.0, 0.8 * n - 170.0 + 7 * np.log(n)
    v = decide(base, retuned, [con, other])
    assert v.outcome == "nothing_missing" and v.confidence == "high"
