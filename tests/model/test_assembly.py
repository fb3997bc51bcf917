"""Element assembly: kinematic (Klingel) checks, 42- vs 17-DOF, explicit 17-DOF equations of the notes."""


import numpy as np
import pytest

from carsway.model.elements import Assembly, Attachment, Body, Creep, Preload, Spring
from carsway.model.param_files import load_vehicle
from carsway.model.stability import stability
from carsway.model.vehicle import LATERAL_DOFS, creep_coefficients_of, linear_matrices

R0, B, LT = 0.43, 0.7465, 1.25  # CRH6 geometry used for the notes §1.4 table


def _wheelset_creep(name, x, lam, f=1.0e7):
    out = []
    for side, s in (("l", 1.0), ("r", -1.0)):
        at = Attachment(name, (x, s * B, 0.0))
        out.append(Creep(f"cx_{name}_{side}", at, "x", f, ((name, "y", -s * lam / R0),)))
        out.append(Creep(f"cy_{name}_{side}", at, "y", f, ((name, "yaw", -1.0),)))
    return out


def _kinematic_wavelength(lm, speed_mps=5.0):
    a0, a1 = lm.state_matrices()
    ev = np.linalg.eigvals(a0 + a1 / speed_mps)
    osc = ev[(ev.imag > 0) & (np.abs(ev) < 20.0)]
    assert len(osc) >= 1
    f = osc.imag.min() / (2 * np.pi)
    return speed_mps / f, osc


@pytest.mark.parametrize("lam, wheelset_m, bogie_m", [
    # notes §1.4 table (r0 = 0.43, b = 0.7465, l_t = 1.25): L_w, L_b.
    (0.021, 24.6, 47.9), (0.033, 19.6, 38.2), (0.050, 15.9, 31.0), (0.100, 11.3, 22.0)])
def test_klingel_wavelengths(lam, wheelset_m, bogie_m):
    # Single free wheelset: L_w = 2 pi sqrt(r0 b / lambda).
    asm = Assembly().add(Body("ws", 1935.0, (950.0, 150.0, 950.0), (0.0, 0.0, R0)), *_wheelset_creep("ws", 0.0, lam))
    lw, _ = _kinematic_wavelength(asm.assemble().select(["ws.y", "ws.yaw"]))
    assert lw == pytest.approx(wheelset_m, rel=0.005)
    # Rigid bogie (very stiff primary): L_b = L_w sqrt(1 + l_t^2 / b^2).
    asm = Assembly().add(Body("bg", 2700.0, (2190.0, 1480.0, 2700.0), (0.0, 0.0, 0.5)))
    for n, x in (("w1", LT), ("w2", -LT)):
        asm.add(Body(n, 1935.0, (950.0, 150.0, 950.0), (x, 0.0, R0)), *_wheelset_creep(n, x, lam))
        for s in (1.0, -1.0):
            p = (x, s, 0.5)
            asm.add(Spring(f"kx{n}{s}", Attachment(n, p, ("pitch",)), Attachment("bg", p), "x", 1e10),
                    Spring(f"ky{n}{s}", Attachment(n, p, ("pitch",)), Attachment("bg", p), "y", 1e10))
    lb, osc = _kinematic_wavelength(asm.assemble().select(["bg.y", "bg.yaw", "w1.y", "w1.yaw", "w2.y", "w2.yaw"]))
    assert lb == pytest.approx(bogie_m, rel=0.005)
    # Creep-dominated kinematic motion at low speed is nearly undamped.
    assert abs(osc.real.max()) < 0.02 * abs(osc).max()


def test_point_kinematics_and_preload_sign():
    # A body hanging below a pivot (support force above the CG) gains roll stiffness P*h,
    # a body standing on a support below the CG loses it (notes §1.5 "pendulum" term).
    for z_support, sign in ((1.0, +1.0), (-1.0, -1.0)):
        asm = Assembly().add(Body("b", 100.0, (10.0, 10.0, 10.0), (0.0, 0.0, 0.0)),
                             Preload("p", Attachment("b", (0.0, 0.0, z_support)), (0.0, 0.0, 981.0)))
        k = asm.assemble().K
        assert k[3, 3] == pytest.approx(sign * 981.0 * abs(z_support))
    asm = Assembly().add(Body("b", 1.0, (1.0, 1.0, 1.0), (1.0, 2.0, 3.0)))
    t = asm.point_rows(Attachment("b", (1.0 + 0.5, 2.0 - 0.25, 3.0 + 2.0)))
    q = np.array([0.0, 0.0, 0.0, 0.01, 0.02, 0.03])  # roll, pitch, yaw
    # notes §1.1: u_x = -y_p psi + z_p theta, u_y = x_p psi - z_p phi, u_z = y_p phi - x_p theta.
    assert t @ q == pytest.approx([0.25 * 0.03 + 2.0 * 0.02, 0.5 * 0.03 - 2.0 * 0.01, -0.25 * 0.01 - 0.5 * 0.02])


def test_suspension_matrices_symmetric_and_positive():
    p = load_vehicle("original").replace(**{"linear.gravity_stiffness": False})
    lm = linear_matrices(p, "42")
    assert lm.n_dof == 42 and len(lm.maxwell_names) == 6
    assert np.allclose(lm.C, lm.C.T) and np.allclose(lm.C_creep, lm.C_creep.T)
    # Creep adds the non-symmetric (circulatory) coupling; without it K is symmetric.
    k_sym = lm.K.copy()
    assert not np.allclose(k_sym, k_sym.T)
    assert np.all(np.diag(lm.M) > 0)
    lat = linear_matrices(p, "17")
    assert lat.dof_names == LATERAL_DOFS
    assert np.all(np.diag(lat.K) > 0)


def _hand_built_17dof(p: dict, v):
    """K, C, C_creep of the explicit 17-DOF equations (notes §1.6), written out independently."""
    names = LATERAL_DOFS
    ix = {n: i for i, n in enumerate(names)}
    n = len(names)
    k, c, cc = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))

    def add(mat, coeffs, value):
        # Add value * r r^T for a relative coordinate r = sum(coeff * q[dof]).
        r = np.zeros(n)
        for dof, a in coeffs.items():
            r[ix[dof]] += a
        mat += value * np.outer(r, r)

    lc, lt = p["lc"], p["lt"]
    for bi, (bogie, s) in enumerate((("bogie_front", 1), ("bogie_rear", -1))):
        for wj, e in ((1, 1), (2, -1)):
            w = f"wheelset_{2 * bi + wj}"
            dp = {f"{w}.y": 1, f"{bogie}.y": -1, f"{bogie}.yaw": -e * lt, f"{bogie}.roll": -p["h_tw"]}
            add(k, dp, 2 * p["kpy"]); add(c, dp, 2 * p["cpy"])
            dpsi = {f"{w}.yaw": 1, f"{bogie}.yaw": -1}
            add(k, dpsi, 2 * p["dp"] ** 2 * p["kpx"]); add(c, dpsi, 2 * p["dp"] ** 2 * p["cpx"])
            add(k, {f"{bogie}.roll": 1}, 2 * p["kpz"] * p["dp"] ** 2)
            add(c, {f"{bogie}.roll": 1}, 2 * p["cpz"] * p["dpv"] ** 2)
            # Wheelset contact (notes §1.6 wheelset equations).
            cc[ix[f"{w}.y"], ix[f"{w}.y"]] += 2 * p["f22"]
            cc[ix[f"{w}.yaw"], ix[f"{w}.yaw"]] += 2 * p["f11"] * p["b"] ** 2
            k[ix[f"{w}.y"], ix[f"{w}.yaw"]] += -2 * p["f22"]
            k[ix[f"{w}.y"], ix[f"{w}.y"]] += p["W"] * p["lam"] / p["b"]
            k[ix[f"{w}.yaw"], ix[f"{w}.y"]] += 2 * p["f11"] * p["b"] * p["lam"] / p["r0"]
            k[ix[f"{w}.yaw"], ix[f"{w}.yaw"]] += -p["W"] * p["lam"] * p["b"]
        ds = {f"{bogie}.y": 1, f"{bogie}.roll": -p["h_ts"], "carbody.y": -1, "carbody.yaw": -s * lc,
              "carbody.roll": -p["h_cs"]}
        add(k, ds, 2 * p["ksy"]); add(c, ds, 2 * p["csy"])
        add(k, {f"{bogie}.yaw": 1, "carbody.yaw": -1}, 2 * p["ksx"] * p["ds"] ** 2)
        add(k, {f"{bogie}.roll": 1, "carbody.roll": -1}, 2 * p["ksz"] * p["ds"] ** 2 + p["kar"])
        add(c, {f"{bogie}.roll": 1, "carbody.roll": -1}, 2 * p["csz"] * p["ds"] ** 2)
    return k, c, cc


def test_assembly_matches_explicit_17dof_equations():
    v = load_vehicle("original").replace(**{"linear.gravity_stiffness": False})
    g, pr, se = v.geometry, v.primary, v.secondary
    cf = creep_coefficients_of(v)
    hand = dict(
        lc=g.bogie_half_distance_m, lt=g.half_wheelbase_m, b=g.contact_half_distance_m, r0=v.wheelset.rolling_radius_m,
        dp=g.primary_spring_half_span_m, dpv=g.primary_damper_half_span_m, ds=g.secondary_spring_half_span_m,
        h_tw=v.bogie.cg_height_m - g.primary_node_height_m,
        h_ts=g.secondary_spring_height_m - v.bogie.cg_height_m,
        h_cs=v.carbody.cg_height_m - g.secondary_spring_height_m,
        kpx=pr.longitudinal_stiffness_npm, kpy=pr.lateral_stiffness_npm, kpz=pr.vertical_stiffness_npm,
        cpx=pr.longitudinal_damping_nspm, cpy=pr.lateral_damping_nspm, cpz=pr.vertical_damping_nspm,
        ksx=se.longitudinal_stiffness_npm, ksy=se.lateral_stiffness_npm, ksz=se.vertical_stiffness_npm,
        csy=se.lateral_damping_nspm, csz=se.vertical_damping_nspm, kar=se.anti_roll_stiffness_nmprad,
        f11=float(cf.f11_n), f22=float(cf.f22_n), W=v.axle_load_n, lam=v.contact.conicity,
    )
    # The notes' primary lateral and vertical springs share one lateral span; make ours equal.
    k_h, c_h, cc_h = _hand_built_17dof(hand, v)
    lm = linear_matrices(v, "17")
    scale = np.abs(k_h).max()
    assert np.abs(lm.K - k_h).max() < 1e-9 * scale
    assert np.abs(lm.C - c_h).max() < 1e-9 * np.abs(c_h).max()
    assert np.abs(lm.C_creep - cc_h).max() < 1e-9 * np.abs(cc_h).max()


def test_42_and_17_dof_agree_on_lateral_modes():
    p = load_vehicle("original")
    v = [200 / 3.6]
    r42 = stability(p, v, dofs="42")
    r17 = stability(p, v, dofs="17")
    df42, df17 = r42.to_pandas(), r17.to_pandas()
    lat42 = df42[df42.in_band & df42.label.str.contains("sway|yaw|hunting")]
    lat17 = df17[df17.in_band & (df17.damping_ratio < 0.5)]  # oscillatory, not near-real pairs
    # Every in-band lateral mode of the 17-DOF model is in the 42-DOF model; the 42-DOF
    # wheelset vertical/roll DOFs sit on stiff Hertz springs, so the roots move very little.
    for f, z in zip(lat17.frequency_hz, lat17.damping_ratio):
        d = np.hypot(lat42.frequency_hz - f, 5 * (lat42.damping_ratio - z))
        assert d.min() < 0.02, (f, z)
    # The 42-DOF model adds vertical modes (bounce, pitch) that the 17-DOF one cannot have.
    assert df42.label.str.contains("bounce|pitch").any() and not df17.label.str.contains("bounce|pitch").any()


def test_maxwell_element_matches_dynamic_stiffness_formula():
    # A Maxwell element between a huge mass and ground, driven harmonically: K*(omega) of notes §3.2.
    from carsway.model.dampers import maxwell_dynamic
    from carsway.model.elements import Maxwell

    ks, cd, f = 2.0e7, 2.0e6, 1.0
    asm = Assembly().add(Body("m", 1.0, (1.0, 1.0, 1.0), (0.0, 0.0, 0.0)),
                         Maxwell("mx", Attachment("m", (0, 0, 0)), Attachment(None, (0, 0, 0)), "y", ks, cd))
    lm = asm.assemble().select(["m.y"])
    w = 2 * np.pi * f
    # Frequency response of the force with the body displacement prescribed: F/X = ks - ks^2/(ks + i w c).
    dyn = ks - ks ** 2 / (ks + 1j * w * lm.damping[0])
    k_dyn, c_dyn = maxwell_dynamic(ks, cd, f)
    assert dyn.real == pytest.approx(k_dyn) and dyn.imag / w == pytest.approx(c_dyn)
