"""Contact geometry search: analytic profiles, symmetry, flange contact, contact table, bad setups."""

import numpy as np
import pytest

from carsway.errors import ParameterError
from carsway.model.contact_table import ContactTable
from carsway.model.wheelrail import Profile, TrackSetup, contact_geometry, equivalent_conicity


def arc_rail(radius_mm=300.0, half_mm=30.0):
    """A rail head that is one circular arc (crown radius R) between two vertical flanks."""
    x = np.arange(-half_mm, half_mm + 1e-9, 0.05)
    z = radius_mm - np.sqrt(radius_mm**2 - x**2)
    xs = np.r_[np.full(50, -half_mm), x, np.full(50, half_mm)]
    zs = np.r_[np.linspace(40, z[0], 50, endpoint=False), z, np.linspace(z[-1], 40, 51)[1:]]
    return Profile("rail", xs * 1e-3, zs * 1e-3, name=f"arc R{radius_mm:g}")


def arc_wheel(d0, r_w_mm, u0_mm):
    """Wheel tread of slope d0 at u0 and profile radius R_w (inf: a cone), with a simple flange."""
    s = np.arange(-70.0, 60.0 + 1e-9, 0.1)
    x = s - u0_mm
    h = -d0 * x + (0.0 if np.isinf(r_w_mm) else x**2 / (2 * r_w_mm))
    h = h - h[np.argmin(np.abs(s))]
    h = np.where(s < -45, h + np.clip(25 * (1 - ((s + 57) / 13) ** 2), 0, None), h)
    return Profile("wheel", (s + 70) * 1e-3, h * 1e-3, name="arc wheel")


def linear_theory(d0, r_w, r_r, r0, l):
    """First-order conicity of circular profiles including the wheelset roll.

    Wickens' contact relation for circular wheel/rail profiles, lambda_w = d0 R_w / (R_w - R_r)
    (A. H. Wickens, Fundamentals of Rail Vehicle Dynamics, 2003, ch. 2; also the reference note
    vehicle-dynamics.md sect. 1.3), completed by the rigid roll: the contact moves by (r0 + R_r) phi
    along the rail, and 2 l phi = delta_r + (z_cL - z_cR).  Solved here for y = 1 (linear).
    """
    k = 1.0 if np.isinf(r_w) else r_w / (r_w - r_r)
    lam_w = d0 * k
    a = np.array([[1.0, -2 * lam_w * (r0 + r_r)], [1.0, 2 * d0 * (r0 - k * (r0 + r_r)) - 2 * l]])
    b = np.array([2 * lam_w, -2 * d0 * (1 - k)])
    dr, _ = np.linalg.solve(a, b)
    return dr / 2


@pytest.mark.parametrize("r_w_mm", [np.inf, 500.0, 1000.0])
def test_circular_profiles_match_linear_theory(r_w_mm):
    d0, r_r = 0.05, 300.0
    crown = 717.5 + 30.0  # gauge point on the flank at 30 mm from the crown
    u0 = crown - r_r * d0 - 750.0  # wheel slope d0 where the rail slope is d0
    g = contact_geometry(arc_wheel(d0, r_w_mm, u0), arc_rail(r_r), setup=TrackSetup(inclination_rad=0.0),
                         y_max_m=0.003, y_step_m=5e-5)
    res = equivalent_conicity(g.y_m, g.delta_r_m, [1e-3], methods=("harmonic",))
    l = g.rail_track_e_left_m[np.argmin(np.abs(g.y_m))]
    want = linear_theory(d0, r_w_mm * 1e-3, r_r * 1e-3, 0.46, l)
    assert res.conicity["harmonic"][0] == pytest.approx(want, rel=0.01)
    if np.isinf(r_w_mm):
        # the pure cone: lambda/(1 - lambda (r0 + R_r)/(l + lambda R_r)); 5 % above lambda from the roll alone
        assert want == pytest.approx(d0 / (1 - d0 * (0.46 + 0.3) / (l + d0 * 0.3)), rel=1e-9)


def test_cone_on_knife_edge_rails_is_its_slope_up_to_roll(rail_r=2.0):
    # on (nearly) knife-edge rails only the r0*phi roll term remains: lambda / (1 - lambda r0 / l)
    d0 = 0.05
    crown = 717.5 + 1.5
    g = contact_geometry(arc_wheel(d0, np.inf, crown - 750.0), arc_rail(rail_r, half_mm=1.5),
                         setup=TrackSetup(inclination_rad=0.0), y_max_m=0.004, y_step_m=1e-4)
    res = equivalent_conicity(g.y_m, g.delta_r_m, [1e-3, 2e-3, 3e-3], methods=("harmonic",))
    l = g.rail_track_e_left_m[np.argmin(np.abs(g.y_m))]
    want = d0 / (1 - d0 * (0.46 + rail_r * 1e-3) / (l + d0 * rail_r * 1e-3))
    assert np.allclose(res.conicity["harmonic"], want, rtol=0.01)


def test_symmetric_pair_is_antisymmetric(geom_s1002_60e1):
    g = geom_s1002_60e1
    assert np.allclose(g.y_m, -g.y_m[::-1], atol=1e-15)
    assert np.allclose(g.delta_r_m, -g.delta_r_m[::-1], atol=1e-12)
    assert np.allclose(g.gamma_left_rad, g.gamma_right_rad[::-1], atol=1e-12)
    assert np.allclose(g.roll_rad, -g.roll_rad[::-1], atol=1e-15)
    i0 = int(np.argmin(np.abs(g.y_m)))
    assert g.delta_r_m[i0] == 0.0
    assert np.all(g.delta_r_m[g.y_m > 1e-3] > 0)  # y to the left -> larger left radius


def test_swapping_sides_flips_delta_r(s1002, rail60):
    worn = arc_wheel(0.03, np.inf, 0.0)
    setup = TrackSetup(r0_left_m=0.46, r0_right_m=0.459)
    a = contact_geometry(s1002, rail60, worn, rail60, setup=setup, y_max_m=0.004, y_step_m=2e-4)
    b = contact_geometry(worn, rail60, s1002, rail60, setup=TrackSetup(r0_left_m=0.459, r0_right_m=0.46),
                         y_max_m=0.004, y_step_m=2e-4)
    assert np.allclose(a.delta_r_m, -b.delta_r_m[::-1], atol=1e-10)


def test_s1002_60e1_flange_contact(geom_s1002_60e1):
    g = geom_s1002_60e1
    jumps = [ev for ev in g.events if ev["kind"] == "jump" and ev["y_m"] > 0]
    assert jumps, "S1002/60E1 1:40 has a tread->flange jump"
    # flange contact between 5 and 7 mm (flangeway clearance of S1002 on 1435/1360 is about 5-7 mm)
    assert 5e-3 < max(ev["y_m"] for ev in jumps) < 7e-3
    # beyond it the contact sits on the flange flank: 60-70 degrees (S1002 flank is 70 degrees)
    big = g.gamma_left_rad[g.y_m > 7.5e-3]
    assert np.all(np.degrees(big) > 45) and np.all(np.degrees(big) < 70.1)
    assert np.any(np.asarray(g.n_contact_left) == 2)


def test_contact_table_round_trip(tmp_path, geom_s1002_60e1):
    table = geom_s1002_60e1.to_contact_table()
    path = tmp_path / "contact_table.csv"
    table.write_csv(path, comment="S1002/60E1 1:40\nround trip")
    back = ContactTable.read_csv(path)
    for name in ("y_m", "delta_r_m", "r_left_m", "r_right_m", "gamma_left_rad", "gamma_right_rad"):
        assert np.allclose(getattr(back, name), getattr(table, name), rtol=1e-8, atol=1e-12)
    for name in ("wheel_contact_left_m", "rail_contact_right_m", "roll_rad", "n_contact_left"):
        assert np.allclose(back.extra[name], table.extra[name], rtol=1e-8, atol=1e-12)
    assert back.interp("delta_r_m", 0.0) == pytest.approx(0.0, abs=1e-12)
    assert back.range_m == pytest.approx((-0.01, 0.01))


def test_wheels_that_miss_the_rails_are_refused(s1002, rail60):
    with pytest.raises(ParameterError, match="does not overlap"):
        contact_geometry(s1002, rail60, setup=TrackSetup(b2b_m=1.20))
    with pytest.raises(ParameterError, match="taping line"):
        shifted = Profile("wheel", s1002.y_m - 0.070, s1002.z_m, name="origin at taping line")
        contact_geometry(shifted, rail60)


def test_track_setup_checks_units():
    with pytest.raises(ParameterError, match="in mm"):
        TrackSetup(gauge_m=1435.0)
    with pytest.raises(ParameterError, match="inclination"):
        TrackSetup(inclination_rad=0.5)
