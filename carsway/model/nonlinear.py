"""The nonlinear vehicle model as "linear part per damper regime + explicit nonlinear remainder".

State ``x = [q, q', w]`` on the free DOFs (``"23"``: the 17 lateral DOFs of
notes §1.6 plus carbody and bogie bounce/pitch; ``"17"``: lateral only) and
one internal piston displacement ``w`` per Maxwell damper.  The equations
are written ``x' = A_r(V_ref) x + b_r + N(x, t)`` where

* ``A_r`` is the assembled linear model (element assembly of
  :mod:`carsway.model.vehicle`, linear Kalker creep at the reference speed,
  constant conicity) with each Maxwell damper in its current **regime** of
  the bilinear law (study §2.3, notes §3.1-3.2): below the unloading force
  ``F_u`` the piston obeys ``c1 w' = F``; above it
  ``w' = sgn(F) V_u + (F - sgn(F) F_u) / c2``.  Both are linear, so the
  bilinear Maxwell element is exact and piecewise linear; ``b_r`` holds the
  constant ``sgn(F) (V_u - F_u / c2)`` of the unloaded dampers.  No smoothing
  of the kink is needed; the regime is decided at the start of each step.
* ``N`` is the remainder of the wheel-rail forces - saturating creep
  (Shen-Hedrick-Elkins or Polach, :mod:`carsway.model.creep`), the nonlinear
  rolling-radius and contact-angle differences relative to the track
  (:mod:`carsway.model.contact`), flange contact, the creep damping at the
  actual speed, cross-level gravity - minus their linear counterparts inside
  ``A_r``; plus lateral bump stops and the forces of the prescribed wheelset
  vertical/roll motion (track input through the primary suspension).

At small amplitude ``N`` vanishes on a straight, smooth track, so the model
is exactly the linear model with ``c1`` dampers (the basis of the
eigenvalue check in the tests).  All arrays carry a leading batch axis
(parameter variants or speeds integrated together).
"""

from __future__ import annotations

import numpy as np

from carsway.errors import ParameterError
from carsway.model.contact import contact_law
from carsway.model.creep import polach_forces, she_saturation
from carsway.model.elements import Attachment
from carsway.model.vehicle import (
    BOGIES,
    DOF_SETS,
    WHEELSETS,
    bogie_x,
    build_assembly,
    creep_coefficients_of,
    linear_matrices,
    wheelset_x,
)

PRESCRIBED_DOFS = [f"{w}.{d}" for w in WHEELSETS for d in ("z", "roll")]


def _col(values, dtype=float) -> np.ndarray:
    return np.asarray(values, dtype=dtype).reshape(-1, 1)


class NonlinearModel:
    """Batched nonlinear model of ``len(params_list)`` vehicles with the same topology.

    Parameters
    ----------
    params_list : sequence of VehicleParams
    dofs : {"23", "17"}
        Free DOF set.

    Raises
    ------
    ParameterError
        Mixed creep laws or contact tables in one batch, or a damper with
        ``c2 <= 0`` (the unloaded regime needs a positive second stage).
    """

    def __init__(self, params_list, dofs: str = "23"):
        if dofs not in DOF_SETS:
            raise ParameterError(f"simulation DOF set must be '23' or '17', got {dofs!r}")
        self.params = tuple(params_list)
        self.dofs = dofs
        laws = {p.creep.law for p in self.params}
        if len(laws) != 1:
            raise ParameterError(f"one batch needs one creep law, got {sorted(laws)}")
        self.creep_law = laws.pop()
        lms = [linear_matrices(p, dofs, dampers="nominal") for p in self.params]
        lm0 = lms[0]
        self.dof_names = list(lm0.dof_names)
        self.n = n = lm0.n_dof
        self.m = m = len(lm0.maxwell_names)
        self.n_state = 2 * n + m
        self.maxwell_names = list(lm0.maxwell_names)
        self.maxwell_groups = list(lm0.maxwell_groups)
        self.mass = np.stack([np.diag(lm.M) for lm in lms])
        parts = [lm.state_matrices() for lm in lms]
        self.a0 = np.stack([a for a, _ in parts])
        self.a1 = np.stack([a for _, a in parts])
        self.maxwell_rows = np.stack([lm.B for lm in lms])  # (B, m, n)
        self.series_stiffness = np.stack([lm.series_stiffness for lm in lms])  # (B, m), n_dampers x k_s
        self.c1 = np.stack([lm.damping for lm in lms])
        self._damper_laws()
        self._contact()
        self._bump_stops()
        self._prescribed()

    # --- construction -------------------------------------------------------------
    def _damper_laws(self):
        c2, vu, fu = [], [], []
        for p in self.params:
            row_c2, row_vu, row_fu = [], [], []
            for g in self.maxwell_groups:
                d = p.yaw_damper if g == "yaw_damper" else p.lateral_damper
                count = p.geometry.yaw_dampers_per_side if g == "yaw_damper" else p.geometry.lateral_dampers_per_bogie
                if d.c2_nspm <= 0:
                    raise ParameterError(f"[{g}] c2_nspm must be > 0 for the time simulation")
                row_c2.append(count * d.c2_nspm)
                row_vu.append(d.unloading_velocity_mps)
                row_fu.append(count * d.unloading_force_n)
            c2.append(row_c2)
            vu.append(row_vu)
            fu.append(row_fu)
        self.c2 = np.array(c2)
        self.unloading_velocity = np.array(vu)
        self.unloading_force = np.array(fu)
        self.offset_unloaded = self.unloading_velocity - self.unloading_force / self.c2

    def _contact(self):
        names = self.dof_names
        self.iy = np.array([names.index(f"{w}.y") for w in WHEELSETS])
        self.ipsi = np.array([names.index(f"{w}.yaw") for w in WHEELSETS])
        self.laws = [contact_law(p) for p in self.params]
        self.use_table = any(law.table is not None for law in self.laws)
        if self.use_table and len(self.params) > 1 and len({p.contact.table for p in self.params}) > 1:
            raise ParameterError("a batch can share one contact table only")
        cf = [creep_coefficients_of(p) for p in self.params]
        self.f11 = _col([float(c.f11_n) for c in cf])
        self.f22 = _col([float(c.f22_n) for c in cf])
        self.ellipse = {k: _col([float(getattr(c, k)) for c in cf]) for k in ("a_m", "b_m", "c11", "c22")}
        # The Kalker reduction factor scales the initial slope of Polach's law too (via G).
        self.shear_modulus = np.array([float(c.shear_modulus_pa) * p.creep.reduction for c, p in zip(cf, self.params)])
        self.r0 = _col([p.wheelset.rolling_radius_m for p in self.params])
        self.b = _col([p.geometry.contact_half_distance_m for p in self.params])
        self.axle_load = _col([p.axle_load_n for p in self.params])
        self.wheel_load = self.axle_load / 2.0
        self.mu = _col([p.creep.friction_coefficient for p in self.params])
        self.polach_k = [(p.creep.polach_k_a, p.creep.polach_k_s) for p in self.params]
        self.lam0 = _col([p.contact.conicity for p in self.params])
        self.eps0 = self.lam0 * _col([p.contact.contact_angle_ratio for p in self.params])
        self.k_power = _col([law.power_coefficient for law in self.laws])
        self.exponent = _col([law.exponent for law in self.laws], dtype=int)
        self.ratio = _col([law.angle_ratio for law in self.laws])
        self.flange_gap = _col([p.contact.flange_gap_m for p in self.params])
        self.flange_k = _col([p.contact.flange_stiffness_npm for p in self.params])
        self.wheelset_x = np.array([wheelset_x(self.params[0])[w] for w in WHEELSETS])

    def _bump_stops(self):
        rows = []
        for p in self.params:
            asm = build_assembly(p, contact=False)
            idx = [asm.dof_names.index(d) for d in self.dof_names]
            r = []
            for b, x in bogie_x(p).items():
                pt = (x, 0.0, p.geometry.bump_stop_height_m)
                r.append(asm.relative_row(Attachment(b, pt), Attachment("carbody", pt), "y")[idx])
            rows.append(r)
        self.bump_rows = np.array(rows)  # (B, 2, n)
        self.bump_gap = _col([p.bump_stop.gap_m for p in self.params])
        self.bump_k = _col([p.bump_stop.stiffness_npm for p in self.params])

    def _prescribed(self):
        kf, cf = [], []
        for p in self.params:
            full = linear_matrices(p, "42", dampers="nominal", contact=False)
            fi = [full.dof_names.index(d) for d in self.dof_names]
            pi = [full.dof_names.index(d) for d in PRESCRIBED_DOFS]
            kf.append(full.K[np.ix_(fi, pi)])
            cf.append(full.C[np.ix_(fi, pi)])
        self.k_prescribed = np.array(kf)  # (B, n, 8)
        self.c_prescribed = np.array(cf)

    # --- linear part per regime ---------------------------------------------------
    def regime_matrix(self, member: int, speed_ref_mps: float, unloaded: np.ndarray) -> np.ndarray:
        """``A_r`` of one batch member at ``speed_ref_mps`` with the dampers flagged ``unloaded``."""
        a = self.a0[member] + self.a1[member] / speed_ref_mps
        n = self.n
        for i in np.flatnonzero(unloaded):
            rate = self.series_stiffness[member, i] / self.c2[member, i]
            a[2 * n + i, :n] = rate * self.maxwell_rows[member, i]
            a[2 * n + i, 2 * n + i] = -rate
        return a

    def damper_force(self, x: np.ndarray) -> np.ndarray:
        """Maxwell element forces ``k_s (B q - w)`` [N], shape (B, m)."""
        if not hasattr(self, "_rows_t"):
            self._rows_t = np.swapaxes(self.maxwell_rows, 1, 2)
        delta = np.matmul(x[:, None, :self.n], self._rows_t)[:, 0, :]
        return self.series_stiffness * (delta - x[:, 2 * self.n:])

    def relative_velocity(self, x: np.ndarray) -> np.ndarray:
        """End-to-end relative velocity of every Maxwell element [m/s], shape (B, m)."""
        if not hasattr(self, "_rows_t"):
            self._rows_t = np.swapaxes(self.maxwell_rows, 1, 2)
        return np.matmul(x[:, None, self.n:2 * self.n], self._rows_t)[:, 0, :]

    def regimes(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unloaded flags (B, m) and the constant-rate offsets ``b_r`` on the w-rows (B, m).

        A damper whose force overshot the unloading bound during the last
        step (the regime is fixed within a step) is put back on the bound
        ``F_u + c2 max(|Delta'| - V_u, 0)`` by moving its massless piston
        state ``w`` - the valve would have opened at the crossing.  This
        modifies ``x`` in place.
        """
        f = self.damper_force(x)
        unloaded = np.abs(f) > self.unloading_force
        if not unloaded.any():
            return unloaded, np.zeros_like(f)
        if True:
            cap = self.unloading_force + self.c2 * np.maximum(
                np.abs(self.relative_velocity(x)) - self.unloading_velocity, 0.0)
            over = unloaded & (np.abs(f) > cap)
            if over.any():
                w = x[:, 2 * self.n:]
                w += np.where(over, np.sign(f) * (np.abs(f) - cap) / self.series_stiffness, 0.0)
        return unloaded, np.where(unloaded, np.sign(f) * self.offset_unloaded, 0.0)

    # --- nonlinear remainder ------------------------------------------------------
    def _prepare_fast(self):
        """Constant coefficients of :meth:`remainder` (computed once)."""
        n = self.n
        iy, ip = self.iy, self.ipsi
        if np.all(np.diff(iy) == 2) and np.all(ip == iy + 1):
            self._sy = slice(int(iy[0]), int(iy[-1]) + 1, 2)
            self._sp = slice(int(ip[0]), int(ip[-1]) + 1, 2)
        else:  # pragma: no cover - other DOF orderings
            self._sy, self._sp = iy, ip
        self._vy = slice(n + self._sy.start, n + self._sy.stop, 2) if isinstance(self._sy, slice) else n + iy
        self._vp = slice(n + self._sp.start, n + self._sp.stop, 2) if isinstance(self._sp, slice) else n + ip
        self._c_dr1, self._c_drn = 2.0 * self.lam0, 2.0 * self.k_power
        # Beyond the flange gap the power law is continued linearly (flange contact takes over).
        self._slope_gap = self._c_dr1 + self.exponent * self._c_drn * self.flange_gap ** (self.exponent - 1)
        hp = (self.exponent - 1) // 2
        self._half_pow = int(hp[0, 0]) if np.all(hp == hp[0, 0]) else hp.astype(float)
        self._c_tg = self.ratio / self.b
        self._c_xr = -1.0 / (2.0 * self.r0)
        self._inv_mun = 1.0 / (self.mu * self.wheel_load)
        self._inv_mw = 1.0 / self.mass[:, iy]
        self._inv_iw = 1.0 / self.mass[:, ip]
        self._inv_mass = 1.0 / self.mass
        self._lin_y = self.axle_load * self.eps0 / self.b
        self._lin_psi_y = 2.0 * self.f11 * self.b * self.lam0 / self.r0
        self._bump_t = np.swapaxes(self.bump_rows, 1, 2)  # (B, n, 2)
        self._m_f11, self._m_f22 = -self.f11, -self.f22
        self._m2f22 = 2.0 * self.f22
        self._half_w = 0.5 * self.axle_load
        self._m2b = -2.0 * self.b
        self._c_yaw_d = 2.0 * self.f11 * self.b * self.b

    def remainder(self, x: np.ndarray, speed_mps: np.ndarray, speed_ref_mps: np.ndarray, inputs: dict,
                  out: np.ndarray | None = None) -> np.ndarray:
        """``N(x)``: nonlinear minus linearised wheel-rail forces, bump stops, track input.

        Parameters
        ----------
        x : ndarray (B, n_state)
        speed_mps, speed_ref_mps : ndarray (B,)
            Actual speed and the speed the linear part was built for.
        inputs : dict
            ``y_track`` (B, 4) alignment at each wheelset [m], ``roll_track``
            and ``roll_rate_track`` (B, 4) [rad, rad/s], ``prescribed_accel``
            (B, n): generalised prescribed-motion forces divided by mass [m/s^2].

        Notes
        -----
        Per wheelset (notes §1.2, spin neglected), with ``y_r = y - y_track``:
        ``xi_x = -dr(y_r) / (2 r0) - b psi' / V`` (left wheel, the right one
        opposite), ``xi_y = (y' + r0 phi'_track) / V - psi``; per-wheel Kalker
        forces ``-f11 xi_x``, ``-f22 xi_y`` saturated together (SHE: scale
        ``1 - u/3 + u^2/27`` for ``u = F / (mu N) < 3``, else ``1/u``; notes
        §5.2); lateral force ``2 F_y - (W/2) d(tan gamma) - W phi_track`` plus
        flange contact; yaw moment ``-2 b F_x``.
        """
        if not hasattr(self, "_sy"):
            self._prepare_fast()
        n = self.n
        q = x[:, :n]
        y, psi = q[:, self._sy], q[:, self._sp]
        yd, psid = x[:, self._vy], x[:, self._vp]
        inv_v = 1.0 / speed_mps[:, None]
        inv_vr = 1.0 / speed_ref_mps[:, None]
        y_rel = y - inputs["y_track"]
        over = np.abs(y_rel) - self.flange_gap
        flange = over.max() > 0.0
        if self.use_table:
            law = self.laws[0]
            dr = law.delta_r(y_rel)
            dtg = law.delta_tan_gamma(y_rel)
        else:
            if flange:
                yc = np.minimum(np.maximum(y_rel, -self.flange_gap), self.flange_gap)
                dr = yc * (self._c_dr1 + self._c_drn * (yc * yc) ** self._half_pow) + self._slope_gap * (y_rel - yc)
            else:
                dr = y_rel * (self._c_dr1 + self._c_drn * (y_rel * y_rel) ** self._half_pow)
            dtg = self._c_tg * dr
        xi_x = self._c_xr * dr - self.b * psid * inv_v
        xi_y = (yd + self.r0 * inputs["roll_rate_track"]) * inv_v - psi
        if self.creep_law == "polach":
            fx, fy = self._creep(xi_x, xi_y)
        else:
            fx, fy = self._m_f11 * xi_x, self._m_f22 * xi_y
            if self.creep_law == "she":
                u_raw = np.sqrt(fx * fx + fy * fy) * self._inv_mun
                if u_raw.max() > 1e-6:
                    u = np.minimum(u_raw, 3.0)
                    scale = np.where(u_raw < 3.0, 1.0 - u / 3.0 + u * u / 27.0, 1.0 / np.maximum(u_raw, 3.0))
                    fx, fy = fx * scale, fy * scale
        # True minus linear (A_r) lateral force and yaw moment per wheelset.
        d_lat = (2.0 * fy - self._half_w * dtg - self.axle_load * inputs["roll_track"]
                 + self._m2f22 * (yd * inv_vr - psi) + self._lin_y * y)
        if flange:
            d_lat -= self.flange_k * np.sign(y_rel) * np.maximum(over, 0.0)
        d_yaw = self._m2b * fx + self._lin_psi_y * y + self._c_yaw_d * psid * inv_vr
        if out is None:
            out = np.zeros((x.shape[0], self.n_state))
        out[:, :n] = 0.0
        out[:, 2 * n:] = 0.0
        out[:, n:2 * n] = inputs["prescribed_accel"]
        out[:, self._vy] += d_lat * self._inv_mw
        out[:, self._vp] += d_yaw * self._inv_iw
        gap = np.matmul(q[:, None, :], self._bump_t)[:, 0, :]
        over_b = np.abs(gap) - self.bump_gap
        if over_b.max() > 0.0:
            f_bump = -self.bump_k * np.sign(gap) * np.maximum(over_b, 0.0)
            out[:, n:2 * n] += np.matmul(f_bump[:, None, :], self.bump_rows)[:, 0, :] * self._inv_mass
        return out

    def _creep(self, xi_x, xi_y):
        """Creep force per wheel: longitudinal on the left wheel and lateral [N] (spin neglected)."""
        if self.creep_law == "polach":
            fx = np.empty_like(xi_x)
            fy = np.empty_like(xi_y)
            for b, (ka, ks) in enumerate(self.polach_k):
                e = {k: float(v[b, 0]) for k, v in self.ellipse.items()}
                fx[b], fy[b] = polach_forces(xi_x[b], xi_y[b], float(self.wheel_load[b, 0]), e["a_m"], e["b_m"],
                                             e["c11"], e["c22"], float(self.shear_modulus[b]),
                                             float(self.mu[b, 0]), k_a=ka, k_s=ks, check=False)
            return fx, fy
        fx, fy = -self.f11 * xi_x, -self.f22 * xi_y
        if self.creep_law == "she":
            fx, fy = she_saturation(fx, fy, self.wheel_load, self.mu, check=False)
        return fx, fy

    # --- outputs ------------------------------------------------------------------
    def piston_velocity(self, x: np.ndarray) -> np.ndarray:
        """Piston velocity ``w'`` [m/s] of every damper from the bilinear law, shape (B, m)."""
        f = self.damper_force(x)
        af = np.abs(f)
        return np.where(af <= self.unloading_force, f / self.c1,
                        np.sign(f) * (self.unloading_velocity + (af - self.unloading_force) / self.c2))

    def index(self, dof: str) -> int:
        return self.dof_names.index(dof)


def bogie_names() -> tuple[str, str]:
    return BOGIES
