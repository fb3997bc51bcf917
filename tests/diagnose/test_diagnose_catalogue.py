"""Every catalogue mechanism: signature, bounded parameters, a model extension that changes the model."""

import numpy as np
import pytest

from carsway.diagnose._blas import blas_threads
from carsway.diagnose.catalogue import Mechanism, catalogue
from carsway.diagnose.sensors import sensor_layout
from carsway.diagnose.stochastic import baseline_spec, respond
from carsway.model.param_files import load_vehicle
from carsway.model.params import VehicleParams

CHANNELS = ["carbody_front_y", "bogie_front_y"]
#: 140 and 200 km/h: a bump stop at the smallest gap a vehicle file allows (5 mm) acts only at 200 km/h
SPEEDS_MPS = [140 / 3.6, 200 / 3.6]


@pytest.fixture(scope="module")
def setup():
    p = load_vehicle("original")
    lay = sensor_layout(p, CHANNELS)
    spec = baseline_spec(p, lay)
    with blas_threads(1):
        base = respond(spec, SPEEDS_MPS)
    return p, spec, base


def test_catalogue_covers_the_issue_list():
    keys = {m.key.split(":")[0] for m in catalogue(CHANNELS)}
    assert {"yaw_damper_unloading", "damper_series_stiffness", "conicity", "creep_saturation", "bump_stop",
            "aerodynamic_load", "flexible_mode", "accelerometer", "track_shape"} <= keys


@pytest.mark.parametrize("mech", catalogue(CHANNELS), ids=lambda m: m.key)
def test_mechanism_contract(mech, setup):
    p, spec, base = setup
    assert mech.title and mech.signature and mech.notes.startswith("notes §11")
    start = mech.start(p)
    for ps in mech.parameters:
        assert ps.lo < ps.hi and ps.lo <= start[ps.name] <= ps.hi, ps.name
        assert ps.unit
    theta = dict(start)
    # values inside the bounds at which the mechanism acts on this track (at 140 km/h piston velocities
    # are about 0.3 mm/s and the carbody-bogie displacement about 1 mm rms there)
    theta.update({"accelerometer:carbody_front_y": {"dz_m": 0.6}, "accelerometer:bogie_front_y": {"dz_m": 0.6},
                  "conicity": {"conicity": 2.0 * p.contact.conicity},
                  "yaw_damper_unloading": {"unloading_velocity_mps": 3e-4, "c2_ratio": 0.01},
                  "bump_stop": {"gap_m": 0.005, "stiffness_npm": 5e6}}.get(mech.key, {}))
    with blas_threads(1):
        r = respond(mech.spectral(spec, theta), SPEEDS_MPS)
    # stable at 140 km/h; at 200 km/h some extensions (creep at its start values) make a limit cycle
    assert r.stable[0]
    d = np.abs(10 * np.log10(r.psd[r.stable] / base.psd[r.stable]))
    assert np.nanmax(d[np.isfinite(d)]) > 0.3, "the extension must change the model"
    text = mech.describe(theta, {}, p) if "params" in mech.describe.__code__.co_varnames else mech.describe(theta, {})
    assert any(ch.isdigit() for ch in text)
    q = mech.vehicle(p, theta)
    if mech.simulated and q is not None:
        assert isinstance(q, VehicleParams) and q != p
    if mech.simulated and type(mech).vehicle is not Mechanism.vehicle:
        # every value inside the fit's bounds is a vehicle the simulation can run: a value it cannot (None)
        # would be simulated as the baseline and scored as the mechanism
        for corner in ({ps.name: ps.lo for ps in mech.parameters}, {ps.name: ps.hi for ps in mech.parameters}):
            q = mech.vehicle(p, {**theta, **corner})
            assert isinstance(q, VehicleParams) and q != p, corner
    if not mech.simulated:
        assert q is None


def test_plausibility_follows_the_signature():
    from carsway.diagnose.catalogue import FlexibleMode, TrackShape, YawDamperUnloading

    amp = {"amplitude": "grows", "low_band": True, "sign": 1, "speeds_all": False, "bodies": ["carbody"]}
    fixed = {"best_collapse": "frequency", "freq_hz": 9.0, "amplitude": "flat", "bodies": ["carbody"]}
    wave = {"best_collapse": "wavelength", "bodies": ["carbody", "bogie"], "amplitude": "flat"}
    assert YawDamperUnloading().plausibility(amp) > YawDamperUnloading().plausibility(fixed)
    assert FlexibleMode().plausibility(fixed) > FlexibleMode().plausibility(amp)
    assert TrackShape().plausibility(wave) > TrackShape().plausibility(amp)
