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
