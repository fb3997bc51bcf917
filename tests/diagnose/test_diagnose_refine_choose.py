"""Which candidates the simulation stage scans (carsway.diagnose.refine._choose)."""

from types import SimpleNamespace

from carsway.diagnose.catalogue import AerodynamicLoad, BumpStop, Conicity, CreepSaturation, DamperSeriesStiffness, \
    FlexibleMode, TrackShape, YawDamperUnloading, accelerometer_candidates
from carsway.diagnose.predict import Structure
from carsway.diagnose.refine import MAX_SCANNED, _choose


def _cand(mech, bic):
    return SimpleNamespace(key=mech.key, bic=bic, structure=Structure(mechanisms=(mech,)))


# the spectral ranking and the signature of mechanism-7035 of the fifth twin-suite run (seed 7035, creep
# saturation hidden): the flexible mode ranked third by BIC and first by the signature
SIG_7035 = {"best_collapse": "none", "amplitude": "flat", "freq_hz": 8.4, "bodies": ["bogie", "carbody"],
            "low_band": False, "sign": -1, "speeds_all": True}


def test_sensor_side_candidates_do_not_take_the_places_of_vehicle_changing_ones():
    acc = accelerometer_candidates(["carbody_front_y"])[0]
    cands = [_cand(DamperSeriesStiffness(), 6249.3), _cand(Conicity(), 6288.3), _cand(FlexibleMode(), 6836.4),
             _cand(BumpStop(), 7405.6), _cand(CreepSaturation(), 11704.1), _cand(acc, 6900.0)]
    notes = []
    chosen = [c.key for c in _choose(cands, None, notes, SIG_7035)]
    vehicle = [k for k in chosen if k not in (FlexibleMode.key, acc.key)]
    # all four vehicle-changing candidates, creep saturation (last by the spectral BIC) among them
    assert set(vehicle) == {"damper_series_stiffness", "conicity", "bump_stop", "creep_saturation"}
    # the sensor-side ones are scanned too: they share the vehicles' simulations
    assert FlexibleMode.key in chosen and acc.key in chosen
    assert notes == []


#: A signature that puts creep saturation last on both rankings (it is also last by BIC below).
SIG_UNLOADING = {"amplitude": "grows", "low_band": True, "sign": 1, "bodies": ["carbody"]}


def _five():
    return [_cand(DamperSeriesStiffness(), 100.0), _cand(Conicity(), 110.0), _cand(BumpStop(), 120.0),
            _cand(CreepSaturation(), 130.0), _cand(YawDamperUnloading(), 140.0)]


def test_every_vehicle_changing_mechanism_of_the_catalogue_is_scanned():
    # the sixth twin run (stop 18, cap 4) left creep saturation unscanned in 3 of its 4 creep cases: the
    # spectral model ranks it last and its signature is weak; the cap is now the catalogue's five
    assert MAX_SCANNED == 5
    chosen = [c.key for c in _choose(_five(), None, [], SIG_UNLOADING)]
    assert sorted(chosen) == sorted(c.key for c in _five())
    assert chosen[:2] == ["damper_series_stiffness", "yaw_damper_unloading"]  # best BIC, best signature


def test_a_cap_takes_the_best_by_bic_and_by_signature_in_turn():
    # with fewer places than candidates (the cap of stop 18, or a catalogue grown past five) the one last
    # on both rankings is left out
    chosen = [c.key for c in _choose(_five(), None, [], SIG_UNLOADING, cap=4)]
    assert chosen[:2] == ["damper_series_stiffness", "yaw_damper_unloading"]
    assert len(chosen) == 4 and "creep_saturation" not in chosen


def test_what_the_simulation_cannot_express_is_noted_and_track_shapes_wait_for_the_finals():
    cands = [_cand(AerodynamicLoad(), 50.0), _cand(TrackShape(), 60.0), _cand(Conicity(), 70.0)]
    notes = []
    chosen = [c.key for c in _choose(cands, None, notes, {})]
    assert chosen == ["conicity"]
    assert len(notes) == 1 and notes[0].startswith("aerodynamic")


# --- the re-tune a simulated candidate carries (refine._retuned_as, refine._file_variants) -----------------

import numpy as np  # noqa: E402

from carsway.diagnose import refine  # noqa: E402
from carsway.diagnose.fit import FitResult, model_parameters  # noqa: E402
from carsway.diagnose.twin import twin_baseline  # noqa: E402

CHANNELS = ("carbody_front_y", "bogie_front_y")
#: The re-tune of the ninth twin run's mechanism-10034 (its four most influential file parameters); the
#: spectral candidates carried the first three of them.
REF_RETUNE = ("primary.longitudinal_stiffness_npm", "contact.reference_amplitude_m", "carbody.yaw_inertia_kgm2",
              "creep.reduction")


def _fr(structure, theta, sd=None, chi2=300.0, n=336):
    k = model_parameters(structure, twin_baseline("original"), CHANNELS)
    return FitResult(structure=structure, theta=theta, sd=sd or {}, chi2=chi2, n_cells=n, n_params=k,
                     bic=chi2 + k * np.log(n), cv=float("nan"), lsd_db=1.0, residuals=None, model=None,
                     stable=np.array([True]), converged=True, message="", backend="spectral")


def _ref_and_candidate():
    base = twin_baseline("original")
    ref_th = {f"retune.{d}": base.get(d) * 1.2 for d in REF_RETUNE}
    ref = _fr(Structure(retune=REF_RETUNE), {"track.level": 1.1, **ref_th},
              {f"retune.{d}": 0.1 * base.get(d) for d in REF_RETUNE})
    # the spectral candidate: three of the four re-tuned values, a stale fourth that its structure ignores
    cand_th = {"track.level": 1.3, "conicity.conicity": 0.0123, **{k: v for k, v in ref_th.items()},
               f"retune.{REF_RETUNE[3]}": 99.0}
    cand = _fr(Structure(mechanisms=(Conicity(),), retune=REF_RETUNE[:3]), cand_th, {"conicity.conicity": 0.001},
               chi2=420.0)
    return base, ref, cand


def test_a_simulated_candidate_carries_the_whole_re_tune_of_its_reference():
    base, ref, cand = _ref_and_candidate()
    nested = refine._retuned_as(cand, ref, base, CHANNELS)
    assert nested.structure.retune == REF_RETUNE and nested.structure.mechanisms == cand.structure.mechanisms
    # every re-tuned value is the reference's (so at its neutral conicity the candidate is the reference)
    for d in REF_RETUNE:
        assert nested.theta[f"retune.{d}"] == ref.theta[f"retune.{d}"]
        assert nested.sd[f"retune.{d}"] == ref.sd[f"retune.{d}"]
    assert nested.theta["conicity.conicity"] == 0.0123 and nested.sd["conicity.conicity"] == 0.001
    assert nested.theta["track.level"] == 1.3
    # BIC's k counts the fourth re-tuned parameter too (fit.model_parameters), the chi2 stays
    assert nested.n_params == cand.n_params + 1 and nested.chi2 == cand.chi2
    assert np.isclose(nested.bic, nested.chi2 + nested.n_params * np.log(nested.n_cells))


class _Sim:
    """A stand-in for the design-bin SimulationPredictor: records the items of its one batch."""

    def __init__(self):
        self.items = []

    def features_many(self, items, segment_s):
        self.items += items
        return [(th, None) for _, th in items]   # the "features" are the theta, read by the _chi2 stand-in


def _variants(monkeypatch, chi_ref, with_ref=True):
    """The spectral candidate scanned to chi2 300 at conicity 0.011; with the reference's whole re-tune it
    gets ``chi_ref``."""
    base, ref, cand = _ref_and_candidate()
    chosen = [cand]
    monkeypatch.setattr(refine, "_chi2", lambda rec, fs, stab, th, config, mask: (chi_ref, 336, None))
    sim, notes = _Sim(), []
    scan_th = {**cand.theta, "conicity.conicity": 0.011}
    cfg = type("C", (), {"sim_design_s": 60.0})()
    out = refine._retune_variants(sim, type("R", (), {"channels": CHANNELS})(), cfg, np.ones((3, 2, 4), bool), chosen,
                                  [(300.0, 0, scan_th)], base, ref if with_ref else None, notes)
    return chosen, out, sim, notes, scan_th, ref


def test_a_scanned_candidate_takes_the_whole_re_tune_where_it_is_lower_in_bic(monkeypatch):
    # 24 cells in the mask: the fourth re-tuned value costs ln(24) = 3.18
    chosen, out, sim, notes, scan_th, ref = _variants(monkeypatch, 296.0)
    assert [it[0].retune for it in sim.items] == [REF_RETUNE]            # one batch
    assert sim.items[0][1]["conicity.conicity"] == 0.011                 # at the scan's optimum
    assert chosen[0].structure.retune == REF_RETUNE and out[0][0] == 296.0
    assert out[0][2][f"retune.{REF_RETUNE[3]}"] == ref.theta[f"retune.{REF_RETUNE[3]}"]   # not the stale 99
    assert len(notes) == 1 and "conicity" in notes[0]
    # not lower: the spectral fit's variant stays, as scanned
    chosen, out, sim, notes, scan_th, ref = _variants(monkeypatch, 297.0)
    assert chosen[0].structure.retune == REF_RETUNE[:3] and out == [(300.0, 0, scan_th)] and notes == []


def test_without_a_re_tuned_reference_the_candidates_stay_as_the_spectral_stage_fitted_them(monkeypatch):
    # the README's unloading twin: its reference is the baseline, and its unloading fits best with the
    # spectral re-tune's values (on the file's values it failed the held-out test, stop 23)
    chosen, out, sim, notes, scan_th, ref = _variants(monkeypatch, 100.0, with_ref=False)
    assert sim.items == [] and chosen[0].structure.retune == REF_RETUNE[:3] and out == [(300.0, 0, scan_th)]


def test_after_a_re_tune_verdict_the_final_model_is_that_re_tune(monkeypatch):
    """Rules 12/13 (verdict.retune_fits): the model after, whose misfit the summary prints, is the reference
    with the check's parameter at its grid value, simulated (refine._retune_final), not the reference."""
    from carsway.diagnose.verdict import Verdict, retune_fits

    base, ref, _ = _ref_and_candidate()
    d = "secondary.lateral_stiffness_npm"
    ch = {"parameter": d, "x": 1.0, "value": 1.3 * base.get(d), "challenger_within_noise": True}
    seen = []

    class _Map:
        valid = np.ones((1, 1, 1), bool)
        r_db = np.zeros((1, 1, 1))

        def misfit_db(self, mask):
            return 0.0

    def rows(sim, rec, config, mask, items):
        seen.extend(items)
        return [(st, th, 330.0, 336, _Map(), None, np.array([True])) for st, th in items]

    monkeypatch.setattr(refine, "_final_rows", rows)
    fr = refine._retune_final(None, type("R", (), {"channels": CHANNELS})(), None, np.ones((1, 1, 1), bool), base,
                              ref, ch)
    assert len(seen) == 1 and fr.structure.retune == REF_RETUNE + (d,)
    assert fr.theta[f"retune.{d}"] == ch["value"] and fr.theta[f"retune.{REF_RETUNE[0]}"] == ref.theta[f"retune.{REF_RETUNE[0]}"]
    assert fr.message.startswith(refine.RETUNE_FINAL) and fr.n_params == ref.n_params + 1 and fr.misfit_db == 0.0
    r13 = Verdict("nothing_missing", "nothing is missing: re-tuning ...", "moderate", (), (), None,
                  ("re-tuned by simulation: on a second track ...",))
    assert retune_fits(r13, ch)
    assert not retune_fits(r13, {**ch, "challenger_within_noise": False})
    assert not retune_fits(Verdict("nothing_missing", "nothing is missing: the baseline fits", "high", (), (), None,
                                   ("baseline within noise",)), ch)
