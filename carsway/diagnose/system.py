"""The vehicle as a linear system with track inputs and sensor outputs, built on the model's assembly.

The model (:mod:`carsway.model.vehicle`) assembles mass, stiffness, damping,
creep-damping and Maxwell rows of the 42-DOF vehicle.  The diagnosis needs
three more things the model does not expose yet, and builds them here from
the model's public pieces (the request to the model owner is in
``docs/diagnose.md``):

* **track inputs** - the alignment ``y_t`` enters every wheel-rail contact as
  ``y_w - y_t`` in the rolling-radius (creep geometric) and gravitational
  stiffness terms (notes §1.2: "replace y by (y - y_track) in the lambda y/r0
  term and in the gravitational term").  So the generalised force of an
  alignment ``y_t`` at wheelset ``w`` is ``K_contact,w[:, w.y] * y_t``.  The
  cross-level enters as a prescribed wheelset roll ``phi_w = c / (2 b)``: the
  wheelset rides on both rails, whose Hertz stiffness (1.3 GN/m) is far above
  the primary suspension, so its roll follows the track; the force on the
  free DOF is ``-(K[:, w.roll] phi + (C + C_creep / V)[:, w.roll] phi')``
  plus the lateral component of the axle load on the tilted track,
  ``-W phi`` on the wheelset (the same terms as the time simulation,
  :mod:`carsway.model.nonlinear`);
* **the contact split per wheelset** - creep-geometric and gravitational
  stiffness are linear in the conicity and creep coefficients, so the
  equivalent-linear (statistically linearised) contact of each wheelset is a
  scaling of its own sub-matrices;
* **output rows** - sensor points from ``Assembly.point_rows`` (notes §1.1),
  piston velocities of the Maxwell dampers, relative displacements of the
  secondary lateral bump stops and of each wheelset against the track.

The free DOFs are the 17 lateral DOFs (notes §0, §1.6); wheelset roll and
vertical motion are prescribed by the track.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace as dc_replace
from functools import lru_cache

import numpy as np

from carsway.errors import ParameterError
from carsway.model.elements import Assembly, Attachment, Creep, DofStiffness
from carsway.model.params import VehicleParams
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

FREE_DOFS = tuple(DOF_SETS["17"])


@dataclass(frozen=True)
class DamperLaw:
    """Bilinear damper law of one Maxwell element (per damper, before the parallel count)."""

    name: str
    group: str
    parallel: int
    series_stiffness_npm: float
    c1_nspm: float
    c2_nspm: float
    unloading_velocity_mps: float


@dataclass(frozen=True, eq=False)
class VehicleSystem:
    """Linear matrices of the 17 free DOFs, split so that contact and dampers can be re-linearised.

    ``K = K_base + sum_w (s_w (l_w Kcx_w + Kcy_w) + l_w Kgrav_w)`` and
    ``C_creep = sum_w s_w Ccreep_w`` with ``l_w = lambda_w / lambda0`` (the
    equivalent conicity over the file's) and ``s_w`` the creep gain of
    wheelset ``w`` (1 = linear Kalker).  Only the longitudinal creep's
    geometric term ``lambda y / r0`` and the gravitational terms scale with the
    conicity; the lateral creep's ``-psi`` does not (notes §1.2-1.3).
    """

    params: VehicleParams
    dof_names: tuple
    m_diag: np.ndarray
    k_base: np.ndarray
    c: np.ndarray
    k_creep: np.ndarray      # (4, n, n) longitudinal creep geometric stiffness (scales with lambda)
    k_creep_y: np.ndarray    # (4, n, n) lateral creep geometric stiffness (-psi; independent of lambda)
    k_grav: np.ndarray       # (4, n, n)
    c_creep: np.ndarray      # (4, n, n)
    roll_k: np.ndarray       # (n, 4)   force per unit wheelset roll (already with the minus sign)
    roll_c: np.ndarray       # (n, 4)   force per unit wheelset roll rate
    roll_cc: np.ndarray      # (n, 4)   force per unit roll rate times V (creep part, divided by V later)
    maxwell_b: np.ndarray    # (m, n)
    dampers: tuple           # DamperLaw per Maxwell element
    wheelset_x_m: np.ndarray  # (4,)
    wheelset_y_index: np.ndarray  # (4,)
    wheelset_yaw_index: np.ndarray  # (4,)
    bump_rows: np.ndarray    # (2, n) secondary lateral relative displacement bogie - carbody at the stop
    f11_n: float
    f22_n: float
    conicity: float
    assembly: Assembly = field(repr=False)
    _free_idx: np.ndarray = field(repr=False)

    @property
    def n(self) -> int:
        return len(self.dof_names)

    @property
    def m(self) -> int:
        return len(self.dampers)

    def index(self, dof: str) -> int:
        return self.dof_names.index(dof)

    def point_row(self, body: str, point_m, axis: str) -> np.ndarray:
        """Row ``T`` with ``u_axis(P) = T q`` on the free DOFs (notes §1.1)."""
        t = self.assembly.point_rows(Attachment(body, tuple(float(v) for v in point_m)))
        return t["xyz".index(axis)][self._free_idx]

    def relative_row(self, a: Attachment, b: Attachment, direction: str) -> np.ndarray:
        return self.assembly.relative_row(a, b, direction)[self._free_idx]

    def free_row(self, dof: str) -> np.ndarray:
        r = np.zeros(self.n)
        r[self.index(dof)] = 1.0
        return r


def _sub(asm: Assembly, elements) -> np.ndarray:
    """Stiffness, damping and creep damping of a subset of elements (full 42-DOF)."""
    sub = Assembly(bodies=list(asm.bodies), elements=list(elements))
    lm = sub.assemble()
    return lm.K, lm.C, lm.C_creep


@lru_cache(maxsize=64)
def vehicle_system(params: VehicleParams) -> VehicleSystem:
    """The split linear system of ``params`` (cached per parameter set).

    Raises
    ------
    ParameterError
        If the vehicle's conicity is not positive (the contact split scales with it).
    """
    if params.contact.conicity <= 0:
        raise ParameterError("the diagnosis model needs a positive contact.conicity")
    asm = build_assembly(params)
    full = linear_matrices(params, "42")
    names = list(full.dof_names)
    free = np.array([names.index(d) for d in FREE_DOFS])
    ix = np.ix_(free, free)
    k_creep, k_creep_y, k_grav, c_creep = [], [], [], []
    for w in WHEELSETS:
        cx = [e for e in asm.elements if isinstance(e, Creep) and e.contact.body == w and e.direction == "x"]
        cy = [e for e in asm.elements if isinstance(e, Creep) and e.contact.body == w and e.direction != "x"]
        gravs = [e for e in asm.elements if isinstance(e, DofStiffness) and e.body_i == w]
        kcx, _, ccx = _sub(asm, cx)
        kcy, _, ccy = _sub(asm, cy)
        kg, _, _ = _sub(asm, gravs)
        k_creep.append(kcx[ix])
        k_creep_y.append(kcy[ix])
        c_creep.append((ccx + ccy)[ix])
        k_grav.append(kg[ix])
    k_creep, k_creep_y, k_grav, c_creep = (np.array(a) for a in (k_creep, k_creep_y, k_grav, c_creep))
    k_free = full.K[ix]
    k_base = k_free - k_creep.sum(axis=0) - k_creep_y.sum(axis=0) - k_grav.sum(axis=0)
    roll_cols = [names.index(f"{w}.roll") for w in WHEELSETS]
    # force on the free DOF of a prescribed wheelset roll: -K[:, roll] phi - (C + C_creep/V)[:, roll] phi'
    roll_k = -full.K[np.ix_(free, roll_cols)]
    roll_c = -full.C[np.ix_(free, roll_cols)]
    roll_cc = -full.C_creep[np.ix_(free, roll_cols)]
    for j, w in enumerate(WHEELSETS):   # lateral gravity component on the tilted track
        roll_k[FREE_DOFS.index(f"{w}.y"), j] -= params.axle_load_n
    two_b = 2.0 * params.geometry.contact_half_distance_m
    dampers = _damper_laws(params, full.maxwell_names, full.maxwell_groups)
    wx = wheelset_x(params)
    bx = bogie_x(params)
    h = params.geometry.bump_stop_height_m
    bump = np.array([
        asm.relative_row(Attachment(b, (bx[b], 0.0, h)), Attachment("carbody", (bx[b], 0.0, h)), "y")[free]
        for b in BOGIES])
    cf = creep_coefficients_of(params)
    return VehicleSystem(
        params=params, dof_names=FREE_DOFS, m_diag=np.diag(full.M)[free].copy(), k_base=k_base,
        c=full.C[ix].copy(), k_creep=k_creep, k_creep_y=k_creep_y, k_grav=k_grav, c_creep=c_creep,
        roll_k=roll_k / two_b, roll_c=roll_c / two_b, roll_cc=roll_cc / two_b,
        maxwell_b=full.B[:, free].copy(), dampers=dampers,
        wheelset_x_m=np.array([wx[w] for w in WHEELSETS]),
        wheelset_y_index=np.array([FREE_DOFS.index(f"{w}.y") for w in WHEELSETS]),
        wheelset_yaw_index=np.array([FREE_DOFS.index(f"{w}.yaw") for w in WHEELSETS]),
        bump_rows=bump, f11_n=float(cf.f11_n), f22_n=float(cf.f22_n),
        conicity=params.contact.conicity, assembly=asm, _free_idx=free,
    )


def _damper_laws(params: VehicleParams, names, groups) -> tuple:
    g = params.geometry
    out = []
    for name, group in zip(names, groups):
        if group == "yaw_damper":
            d, n = params.yaw_damper, g.yaw_dampers_per_side
        elif group == "lateral_damper":
            d, n = params.lateral_damper, g.lateral_dampers_per_bogie
        else:  # pragma: no cover - the model has only these two Maxwell groups today
            raise ParameterError(f"Maxwell element {name!r} of unknown group {group!r}")
        out.append(DamperLaw(name, group, int(n), d.series_stiffness_npm, d.c1_nspm, d.c2_nspm,
                             d.unloading_velocity_mps))
    return tuple(out)


def with_dampers(system: VehicleSystem, group: str, **changes) -> VehicleSystem:
    """A copy whose dampers of ``group`` have changed law values (e.g. ``unloading_velocity_mps=0.005``)."""
    d = tuple(dc_replace(x, **changes) if x.group == group else x for x in system.dampers)
    return dc_replace(system, dampers=d)
