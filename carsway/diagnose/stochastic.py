"""Fast model spectra: the stochastic response of the vehicle to track irregularity, statistically linearised.

For each speed the response PSD of an output ``o`` to the independent track
components ``c`` (alignment, cross-level) is

``S_o(f) = sum_c |H_oc(f)|^2 S_c(f),   S_c(f) = S_c,x(f / V) / V``

(the spatial PSD in m^2/(1/m) seen at speed V, notes §4.4 and §10.2, and the
"frequency-domain stochastic analysis" of commercial codes, notes §7).
``H_oc`` sums the contributions of the four wheelsets with their delays
``tau_w = (x_1 - x_w) / V`` and comes from the modal form of the state matrix,
``H = C V diag(1 / (i omega - s_k)) V^-1 b``.

The nonlinear elements of the vehicle file are replaced by equivalent linear
ones whose value depends on the rms of their own motion (statistical
linearisation, notes §11 "Statistical linearisation"; Roberts & Spanos,
*Random Vibration and Statistical Linearization*, Wiley 1990, ch. 5):

* bilinear damper (Maxwell element, notes §3.1): for a Gaussian piston
  velocity of rms ``sigma``, ``c_eq = E[v F(v)] / E[v^2] = c2 + (c1 - c2) erf(v_u / (sqrt(2) sigma))``
  (Stein's lemma: ``E[v g(v)] = sigma^2 E[g'(v)]``);
* cubic rolling-radius difference (contact section of the vehicle file,
  ``Delta r / 2 = lambda0 y + kappa y^3`` with the harmonic equivalent
  conicity ``lambda0 + 3/4 kappa A^2`` equal to ``conicity_at_reference`` at
  ``reference_amplitude_m``): ``lambda_eq = lambda0 + 3 kappa sigma^2``;
* dead-zone springs (secondary lateral bump stop, flange contact):
  ``k_eq = k erfc(g / (sqrt(2) sigma))``;
* creep saturation (Shen-Hedrick-Elkins cubic, notes §5.2): the gain
  ``E[u h(u)] / E[u^2]`` of the saturation curve for a Gaussian creep force.

The rms values come from the response itself, so the equivalents are
iterated to a fixed point.  The notes warn that this is approximate near
limit cycles (§10.8); where the equivalent-linear vehicle is unstable the
speed is flagged and no spectrum is returned.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
from scipy.special import erf, erfc

from carsway.errors import ParameterError
from carsway.model.params import STANDARD_GRAVITY_MPS2, VehicleParams
from carsway.model.track import spectrum_psd
from carsway.diagnose.sensors import SensorLayout
from carsway.diagnose.system import VehicleSystem, vehicle_system

#: Default model frequency grid [Hz]: log-spaced, 0.86 % steps.
DEFAULT_FREQ_HZ = np.geomspace(0.1, 25.0, 640)
#: Coarser grid used while iterating the equivalent-linear elements [Hz].
ITER_FREQ_HZ = np.geomspace(0.1, 25.0, 260)
TRACK_COMPONENTS = ("alignment", "cross_level")


# --------------------------------------------------------------------------- the pieces of a model


@dataclass(frozen=True)
class TrackInput:
    """Track irregularity assumed by the model.

    ``S_x(k) = level * S_spectrum(k) * (k / k_ref)^slope`` inside
    ``wavelength_range_m`` and zero outside, ``k_ref = 1 / ref_wavelength_m``;
    the same level and slope for every component.
    """

    spectrum: str = "tbt3352"
    level: float = 1.0
    slope: float = 0.0
    ref_wavelength_m: float = 30.0
    wavelength_range_m: tuple = (2.0, 200.0)
    components: tuple = TRACK_COMPONENTS
    long_wave_gain: float = 1.0
    long_wave_corner_m: float = 70.0

    def spatial_psd(self, k_cpm: np.ndarray, component: str) -> np.ndarray:
        """Spatial PSD [m^2/(1/m)] at spatial frequency ``k_cpm`` [1/m] (0 outside the range)."""
        k = np.asarray(k_cpm, dtype=float)
        lo, hi = 1.0 / self.wavelength_range_m[1], 1.0 / self.wavelength_range_m[0]
        inside = (k >= lo) & (k <= hi)
        out = np.zeros(k.shape)
        if inside.any():
            ki = k[inside]
            s = spectrum_psd(self.spectrum, ki, component) * self.level * (ki * self.ref_wavelength_m) ** self.slope
            if self.long_wave_gain != 1.0:
                # extra energy at wavelengths beyond the corner (the EN 13848 D3 band, notes §10.1)
                u = 1.0 / (ki * self.long_wave_corner_m)
                s = s * (1.0 + (self.long_wave_gain - 1.0) * u**4 / (1.0 + u**4))
            out[inside] = s
        return out

    def time_psd(self, f_hz: np.ndarray, speed_mps: float, component: str) -> np.ndarray:
        """PSD [m^2/Hz] of the component seen by a wheelset at speed V: ``S_x(f/V) / V``."""
        return self.spatial_psd(np.asarray(f_hz) / speed_mps, component) / speed_mps


@dataclass(frozen=True)
class SensorModel:
    """Output equation of one accelerometer.

    ``a = F_flex(omega) [ -omega^2 T_p q + g_gain g phi_body ] cos(tilt) + ...``

    Attributes
    ----------
    channel, body : str
    point_m : (x, y, z) [m]
    gravity_gain : float
        0 for a kinematic acceleration, 1 for a sensor fixed to the body that
        also measures the gravity component ``g phi`` of its roll (notes §11, 8a).
    tilt_rad : float
        Rotation of the measuring axis towards the vertical (8c); picks up the
        roll-induced vertical motion of the point.
    flex : tuple of (f_hz, zeta, gain)
        Local modes excited by the body motion at the sensor (7).
    noise_psd : float
        White measurement-noise floor [(m/s^2)^2/Hz].
    """

    channel: str
    body: str
    point_m: tuple
    gravity_gain: float = 0.0
    tilt_rad: float = 0.0
    flex: tuple = ()
    noise_psd: float = 0.0


@dataclass(frozen=True)
class ExtraInput:
    """An independent force input (e.g. aerodynamic) on the free DOFs.

    ``force`` is the generalised force vector per unit input; the input PSD is
    ``level * (V / 55.6 m/s)^speed_power / (1 + (f / corner_hz)^2)`` [unit^2/Hz].
    """

    name: str
    force: tuple
    level: float
    speed_power: float = 4.0
    corner_hz: float = 1.0

    def psd(self, f_hz: np.ndarray, speed_mps: float) -> np.ndarray:
        return self.level * (speed_mps / 55.56) ** self.speed_power / (1.0 + (np.asarray(f_hz) / self.corner_hz) ** 2)


@dataclass(frozen=True)
class ModelSpec:
    """Everything the fast model needs: vehicle, equivalent-linear laws, track, sensors, extras.

    Build the baseline with :func:`baseline_spec`; the catalogue's mechanisms
    return modified copies (``dataclasses.replace``).
    """

    params: VehicleParams
    sensors: tuple
    track: TrackInput = TrackInput()
    damper_changes: tuple = ()        # ((group, {field: value}), ...)
    conicity: float | None = None     # small-amplitude equivalent conicity (None: the file's)
    conicity_at_reference: float | None = None
    reference_amplitude_m: float | None = None
    conicity_exponent: int | None = None
    flange_gap_m: float | None = None
    flange_stiffness_npm: float | None = None
    bump_gap_m: float | None = None
    bump_stiffness_npm: float | None = None
    creep_scale: float = 1.0          # multiplies the file's creep coefficients
    friction: float | None = None
    creep_saturation: bool | None = None
    extra_inputs: tuple = ()
    extra_springs: tuple = ()         # ((row tuple, k_npm, c_nspm), ...) linear elements on the free DOFs

    def with_changes(self, **kw) -> "ModelSpec":
        return replace(self, **kw)


def baseline_spec(params: VehicleParams, layout: SensorLayout, track: TrackInput | None = None) -> ModelSpec:
    """The model of the vehicle file as it is: kinematic sensors at their points, no extras."""
    sensors = tuple(SensorModel(s.channel, s.body, tuple(s.point_m)) for s in layout.sensors)
    return ModelSpec(params=params, sensors=sensors, track=track or TrackInput())


# --------------------------------------------------------------------------- equivalent-linear laws


def bilinear_gain(sigma_mps, c1, c2, v_u):
    """Equivalent damping [N*s/m] of the bilinear law for a Gaussian velocity of rms ``sigma``."""
    s = np.maximum(np.asarray(sigma_mps, dtype=float), 1e-12)
    return c2 + (c1 - c2) * erf(v_u / (np.sqrt(2.0) * s))


def deadzone_gain(sigma_m, gap_m, k_npm):
    """Equivalent stiffness [N/m] of a spring acting beyond ``+-gap`` for a Gaussian displacement."""
    s = np.maximum(np.asarray(sigma_m, dtype=float), 1e-12)
    return k_npm * erfc(gap_m / (np.sqrt(2.0) * s))


@lru_cache(maxsize=1)
def _she_table():
    z = np.linspace(-9.0, 9.0, 3601)
    pz = np.exp(-0.5 * z * z) / np.sqrt(2 * np.pi)
    sig = np.geomspace(1e-4, 50.0, 400)
    u = sig[:, None] * z[None, :]
    au = np.abs(u)
    h = np.where(au < 3.0, au - au**2 / 3.0 + au**3 / 27.0, 1.0) * np.sign(u)
    gain = np.trapezoid(u * h * pz, z, axis=1) / np.trapezoid(u * u * pz, z, axis=1)
    return np.log(sig), gain


def she_gain(sigma_u):
    """Statistical-linearisation gain of the SHE creep saturation for a Gaussian ``u = F'/(mu N)``."""
    ls, g = _she_table()
    return np.interp(np.log(np.maximum(np.asarray(sigma_u, dtype=float), 1e-4)), ls, g)


# --------------------------------------------------------------------------- the response


@dataclass(frozen=True, eq=False)
class ModelResponse:
    """Model spectra at a set of speeds.

    Attributes
    ----------
    speeds_mps : (nb,)
    freq_hz : (F,)
    channels : tuple of str
    psd : (nb, ns, F) [(m/s^2)^2/Hz]; NaN where the speed is unstable
    csd : dict (a, b) -> (nb, F) complex cross-spectra of sensor pairs
    stable, converged : (nb,) bool
    eigenvalues : (nb, N) complex state-matrix eigenvalues of the equivalent-linear vehicle
    equivalents : dict name -> (nb, k) equivalent values (``damper_c_nspm``, ``conicity``, ``creep_gain``,
        ``bump_k_npm``, ``flange_k_npm``)
    rms : dict name -> (nb, k) (``piston_velocity_mps``, ``wheelset_rel_m``, ``bump_rel_m``)
    notes : tuple of str
    """

    speeds_mps: np.ndarray
    freq_hz: np.ndarray
    channels: tuple
    psd: np.ndarray
    csd: dict
    stable: np.ndarray
    converged: np.ndarray
    eigenvalues: np.ndarray
    equivalents: dict
    rms: dict
    notes: tuple = ()

    def to_pandas(self):
        import pandas as pd

        rows = []
        for b, v in enumerate(self.speeds_mps):
            for i, ch in enumerate(self.channels):
                rows.append(pd.DataFrame({"speed_mps": v, "channel": ch, "freq_hz": self.freq_hz,
                                          "psd_m2ps4_per_hz": self.psd[b, i]}))
        return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()


@dataclass
class _State:
    """Equivalent-linear values per speed (warm start between calls)."""

    c_eq: np.ndarray      # (nb, m) per damper (one damper, before the parallel count)
    lam: np.ndarray       # (nb, 4)
    s_creep: np.ndarray   # (nb, 4)
    k_bump: np.ndarray    # (nb, 2)
    k_flange: np.ndarray  # (nb, 4)


def _laws(spec: ModelSpec, system: VehicleSystem):
    """Damper laws after the spec's changes: arrays (m,) of parallel, k_s, c1, c2, v_u."""
    changes = dict(spec.damper_changes)
    par, ks, c1, c2, vu = [], [], [], [], []
    for d in system.dampers:
        ch = changes.get(d.group, {})
        par.append(d.parallel)
        ks.append(ch.get("series_stiffness_npm", d.series_stiffness_npm))
        c1.append(ch.get("c1_nspm", d.c1_nspm))
        c2.append(ch.get("c2_nspm", d.c2_nspm))
        vu.append(ch.get("unloading_velocity_mps", d.unloading_velocity_mps))
    return tuple(np.array(v, dtype=float) for v in (par, ks, c1, c2, vu))


#: How the equivalent conicity of a random wheelset motion is formed: "gaussian" (statistical
#: linearisation, E[y dr(y)/2] / sigma^2) or "harmonic" (the describing function at A = sqrt(2) sigma).
CONICITY_LINEARISATION = "gaussian"


def _contact_params(spec: ModelSpec) -> VehicleParams:
    ch = {f"contact.{k}": getattr(spec, k) for k in
          ("conicity", "conicity_at_reference", "reference_amplitude_m") if getattr(spec, k) is not None}
    if spec.conicity_exponent is not None:
        ch["contact.conicity_exponent"] = spec.conicity_exponent
    return spec.params.replace(_note="diagnosis contact law", **ch) if ch else spec.params


def _delta_r_function(params: VehicleParams):
    """``delta_r(y)`` of the vehicle's contact law (the model's, carsway.model.contact, when available)."""
    try:
        from carsway.model.contact import contact_law
    except ImportError:  # pragma: no cover - older model without the nonlinear contact module
        c = params.contact
        k3 = (4.0 / 3.0) * (c.conicity_at_reference - c.conicity) / c.reference_amplitude_m ** 2
        return lambda y: 2.0 * (c.conicity * y + k3 * y ** 3)
    return contact_law(params).delta_r


@lru_cache(maxsize=256)
def _conicity_table(params: VehicleParams, method: str):
    """Equivalent conicity against rms relative wheelset displacement: (log sigma grid, lambda_eq)."""
    dr = _delta_r_function(params)
    sig = np.geomspace(1e-5, 0.02, 200)
    if method == "gaussian":
        z, wz = np.polynomial.hermite_e.hermegauss(80)
        wz = wz / wz.sum()
        y = sig[:, None] * z[None, :]
        lam = (wz[None, :] * y * dr(y) / 2.0).sum(axis=1) / sig**2
    else:
        t = (np.arange(256) + 0.5) * 2 * np.pi / 256
        a = np.sqrt(2.0) * sig
        y = a[:, None] * np.sin(t)[None, :]
        lam = (dr(y) / 2.0 * np.sin(t)[None, :]).sum(axis=1) * (2 * np.pi / 256) / (np.pi * a)
    lam0 = float(lam[0])
    return np.log(sig), np.clip(lam, 0.2 * lam0, 2.0)


def _conicity_of(params: VehicleParams, sigma_m: np.ndarray) -> np.ndarray:
    ls, lam = _conicity_table(params, CONICITY_LINEARISATION)
    return np.interp(np.log(np.maximum(sigma_m, 1e-5)), ls, lam)


class _Engine:
    """State matrices, modal inputs and outputs of one ModelSpec at a set of speeds."""

    def __init__(self, spec: ModelSpec, speeds_mps: np.ndarray):
        self.spec = spec
        self.sys = vehicle_system(spec.params)
        self.v = np.asarray(speeds_mps, dtype=float)
        self.nb = len(self.v)
        s = self.sys
        self.n, self.m = s.n, s.m
        self.N = 2 * self.n + self.m
        self.par, self.ks1, self.c1, self.c2, self.vu = _laws(spec, s)
        self.ks = self.par * self.ks1
        self.contact_params = _contact_params(spec)
        self.lam0 = self.contact_params.contact.conicity
        p = spec.params
        self.flange_gap = p.contact.flange_gap_m if spec.flange_gap_m is None else spec.flange_gap_m
        self.flange_k = p.contact.flange_stiffness_npm if spec.flange_stiffness_npm is None else spec.flange_stiffness_npm
        self.bump_gap = p.bump_stop.gap_m if spec.bump_gap_m is None else spec.bump_gap_m
        self.bump_k = p.bump_stop.stiffness_npm if spec.bump_stiffness_npm is None else spec.bump_stiffness_npm
        self.mu = p.creep.friction_coefficient if spec.friction is None else spec.friction
        sat = p.creep.law != "linear" if spec.creep_saturation is None else spec.creep_saturation
        self.saturation = bool(sat)
        self.minv = 1.0 / s.m_diag
        k_extra = np.zeros((self.n, self.n))
        c_extra = np.zeros((self.n, self.n))
        for row, k, c in spec.extra_springs:
            r = np.asarray(row, dtype=float)
            k_extra += k * np.outer(r, r)
            c_extra += c * np.outer(r, r)
        self.k_extra, self.c_extra = k_extra, c_extra
        self.wheel_load = p.wheel_load_n
        self.r0 = p.wheelset.rolling_radius_m
        self.b = p.geometry.contact_half_distance_m
        self.tau = (s.wheelset_x_m[0] - s.wheelset_x_m)[None, :] / self.v[:, None]  # (nb, 4)

    # --- matrices ----------------------------------------------------------------------
    def state_matrices(self, st: _State) -> np.ndarray:
        s, n, m, nb = self.sys, self.n, self.m, self.nb
        l_w = st.lam / s.conicity                                  # (nb, 4)
        k = (s.k_base[None] + self.k_extra[None]
             + np.einsum("bw,wij->bij", self.spec.creep_scale * st.s_creep * l_w, s.k_creep)
             + np.einsum("bw,wij->bij", self.spec.creep_scale * st.s_creep, s.k_creep_y)
             + np.einsum("bw,wij->bij", l_w, s.k_grav))
        yi = s.wheelset_y_index
        for w in range(4):
            k[:, yi[w], yi[w]] += st.k_flange[:, w]
        k += np.einsum("bj,ji,jk->bik", st.k_bump, s.bump_rows, s.bump_rows)
        cc = np.einsum("bw,wij->bij", self.spec.creep_scale * st.s_creep, s.c_creep)
        c = s.c[None] + self.c_extra[None] + cc / self.v[:, None, None]
        B, ks = s.maxwell_b, self.ks
        btk = B.T * ks
        a = np.zeros((nb, self.N, self.N))
        a[:, :n, n:2 * n] = np.eye(n)
        a[:, n:2 * n, :n] = -self.minv[None, :, None] * (k + (btk @ B)[None])
        a[:, n:2 * n, n:2 * n] = -self.minv[None, :, None] * c
        a[:, n:2 * n, 2 * n:] = (self.minv[:, None] * btk)[None]
        rate = ks[None, :] / (self.par[None, :] * st.c_eq)       # (nb, m)
        a[:, 2 * n:, :n] = rate[:, :, None] * B[None]
        idx = np.arange(m)
        a[:, 2 * n + idx, 2 * n + idx] = -rate
        return a

    def input_forces(self, st: _State) -> dict:
        """Per component: (F0 (nb, 4, n), F1 (nb, 4, n)) generalised forces per unit input and per unit rate."""
        s = self.sys
        l_w = st.lam / s.conicity
        yi = s.wheelset_y_index
        kc = s.k_creep[np.arange(4), :, yi]                                 # (4, n): column w.y of wheelset w
        kg = s.k_grav[np.arange(4), :, yi]
        kcol = (self.spec.creep_scale * st.s_creep * l_w)[:, :, None] * kc[None] + l_w[:, :, None] * kg[None]
        out = {}
        comps = self.spec.track.components
        if "alignment" in comps:
            out["alignment"] = (kcol, np.zeros_like(kcol))
        if "cross_level" in comps:
            f0 = np.broadcast_to(s.roll_k.T[None], (self.nb, 4, self.n))
            f1 = s.roll_c.T[None] + (self.spec.creep_scale * st.s_creep)[:, :, None] * s.roll_cc.T[None] / self.v[:, None, None]
            out["cross_level"] = (np.array(f0), f1)
        return out

    # --- modal response ------------------------------------------------------------------
    def modal(self, a: np.ndarray):
        lam, vec = np.linalg.eig(a)
        vinv = np.linalg.inv(vec)
        return lam, vec, vinv

    def responses(self, lam, vec, vinv, forces: dict, rows: np.ndarray, f: np.ndarray, track_sub=None):
        """Complex responses ``Y[c]`` (nb, n_rows, F) of state rows ``rows`` (nb or 1, n_rows, N) per unit input.

        ``track_sub`` (n_rows, 4) subtracts the alignment input itself from rows that are relative to the track.
        """
        n = self.n
        w = 2 * np.pi * f
        jw = 1j * w
        cv = rows @ vec                                        # (nb, r, N)
        den = 1.0 / (jw[None, None, :] - lam[:, :, None])     # (nb, N, F)
        out = {}
        vin_acc = vinv[:, :, n:2 * n] * self.minv[None, None, :]  # (nb, N, n)
        delay = np.exp(-jw[None, None, :] * self.tau[:, :, None])   # (nb, 4, F)
        for comp, (f0, f1) in forces.items():
            g0 = vin_acc @ np.swapaxes(f0, 1, 2)               # (nb, N, 4)
            z = g0 @ delay
            if np.any(f1):
                z = z + jw[None, None, :] * ((vin_acc @ np.swapaxes(f1, 1, 2)) @ delay)
            y = cv @ (z * den)                                  # (nb, r, F)
            if comp == "alignment" and track_sub is not None:
                y = y - track_sub[None] @ delay
            out[comp] = y
        for ex in self.spec.extra_inputs:
            g0 = vin_acc @ np.asarray(ex.force, dtype=float)
            out[ex.name] = cv @ (g0[:, :, None] * den)
        return out

    def input_psd(self, f: np.ndarray) -> dict:
        tr = self.spec.track
        out = {c: np.array([tr.time_psd(f, v, c) for v in self.v]) for c in tr.components}
        for ex in self.spec.extra_inputs:
            out[ex.name] = np.array([ex.psd(f, v) for v in self.v])
        return out


def _internal_rows(eng: _Engine, st: _State):
    """State rows of the internal quantities the equivalent-linear laws need."""
    s, n, m, nb, N = eng.sys, eng.n, eng.m, eng.nb, eng.N
    rows = np.zeros((nb, m + 4 + 4 + 4 + 2, N))
    rate = eng.ks[None, :] / (eng.par[None, :] * st.c_eq)
    for j in range(m):                                      # piston velocity (k_s/c)(B q - w)
        rows[:, j, :n] = rate[:, j, None] * s.maxwell_b[j][None]
        rows[:, j, 2 * n + j] = -rate[:, j]
    yi, ψi = s.wheelset_y_index, s.wheelset_yaw_index
    for w in range(4):
        rows[:, m + w, yi[w]] = 1.0                          # y_w (minus track, below)
        # lateral creepage y'/V - psi
        rows[:, m + 4 + w, n + yi[w]] = 1.0 / eng.v
        rows[:, m + 4 + w, ψi[w]] = -1.0
        # longitudinal creepage lambda (y - y_t)/r0 + b psi'/V
        rows[:, m + 8 + w, yi[w]] = st.lam[:, w] / eng.r0
        rows[:, m + 8 + w, n + ψi[w]] = eng.b / eng.v
    rows[:, m + 12:m + 14, :n] = s.bump_rows[None]
    sub = np.zeros((rows.shape[1], 4))
    for w in range(4):
        sub[m + w, w] = 1.0
    return rows, sub


def _variance(y: dict, psd: dict, f: np.ndarray) -> np.ndarray:
    tot = 0.0
    for c, yc in y.items():
        tot = tot + np.abs(yc) ** 2 * psd[c][:, None, :]
    return np.trapezoid(tot, f, axis=-1)


def _initial_state(eng: _Engine) -> _State:
    nb = eng.nb
    return _State(
        c_eq=np.tile(eng.c1, (nb, 1)), lam=np.full((nb, 4), eng.lam0), s_creep=np.ones((nb, 4)),
        k_bump=np.zeros((nb, 2)), k_flange=np.zeros((nb, 4)))


_LOG_FIELDS = ("c_eq", "lam", "s_creep")
_LIN_FIELDS = ("k_bump", "k_flange")


def _mix(old: _State, new: _State, w: np.ndarray, mask: np.ndarray) -> _State:
    """``old`` moved a fraction ``w`` (per speed) towards ``new`` where ``mask`` (log space for gains)."""
    out = {}
    ww = np.where(mask, w, 0.0)[:, None]
    for f in _LOG_FIELDS:
        a, b = getattr(old, f), np.maximum(getattr(new, f), 1e-12)
        out[f] = np.exp((1 - ww) * np.log(a) + ww * np.log(b))
    for f in _LIN_FIELDS:
        a, b = getattr(old, f), getattr(new, f)
        out[f] = (1 - ww) * a + ww * b
    return _State(**out)


#: The equivalent conicity and creep gain are formed from the quadratic mean of the four wheelsets'
#: rms values and applied to all of them: one degree of freedom each per speed.  Per-wheelset values
#: made the fixed point ill-conditioned for the steep worn-profile laws (the leading and trailing
#: wheelsets trade amplitude), and the time simulation is there for the detail.
UNIFORM_CONTACT = True


def _targets(eng: _Engine, sig: np.ndarray) -> _State:
    """Equivalent-linear values implied by the rms values ``sig`` (see the module docstring)."""
    m = eng.m
    c = bilinear_gain(sig[:, :m], eng.c1[None], eng.c2[None], eng.vu[None])
    sy = sig[:, m:m + 4]
    if UNIFORM_CONTACT:
        sy_eff = np.repeat(np.sqrt(np.mean(sy**2, axis=1, keepdims=True)), 4, axis=1)
    else:
        sy_eff = sy
    lam = _conicity_of(eng.contact_params, np.minimum(sy_eff, 0.02))
    kf = deadzone_gain(sy, eng.flange_gap, eng.flange_k)
    kb = deadzone_gain(sig[:, m + 12:m + 14], eng.bump_gap, eng.bump_k)
    if eng.saturation:
        su = eng.spec.creep_scale * np.sqrt((eng.sys.f11_n * sig[:, m + 8:m + 12]) ** 2
                                            + (eng.sys.f22_n * sig[:, m + 4:m + 8]) ** 2) / (eng.mu * eng.wheel_load)
        if UNIFORM_CONTACT:
            su = np.repeat(np.sqrt(np.mean(su**2, axis=1, keepdims=True)), 4, axis=1)
        s = she_gain(su)
    else:
        s = np.ones_like(sy)
    return _State(c, lam, s, kb, kf)


def _distance(a: _State, b: _State) -> np.ndarray:
    d = np.zeros(a.c_eq.shape[0])
    for f in _LOG_FIELDS:
        d = np.maximum(d, np.max(np.abs(np.log(np.maximum(getattr(b, f), 1e-12) / getattr(a, f))), axis=1))
    return d


def _rms(eng: _Engine, st: _State, level: float, f: np.ndarray, psd: dict):
    a = eng.state_matrices(st)
    lam, vec, vinv = eng.modal(a)
    stable = lam.real.max(axis=1) < -1e-6
    rows, sub = _internal_rows(eng, st)
    y = eng.responses(lam, vec, vinv, eng.input_forces(st), rows, f, track_sub=sub)
    var = level * _variance(y, psd, f)
    return np.sqrt(np.maximum(var, 0.0)), stable


#: Excitation levels (fractions of the track PSD) of the continuation from the linear regime.
CONTINUATION_LEVELS = (0.05, 0.25, 0.6, 1.0)


def _log_state(st: _State) -> np.ndarray:
    return np.concatenate([np.log(getattr(st, f)) for f in _LOG_FIELDS], axis=1)


def _from_log(x: np.ndarray, like: _State, k_bump, k_flange) -> _State:
    out, i = {}, 0
    for f in _LOG_FIELDS:
        w = getattr(like, f).shape[1]
        out[f] = np.exp(x[:, i:i + w])
        i += w
    return _State(out["c_eq"], out["lam"], out["s_creep"], k_bump, k_flange)


def _log_bounds(eng, st: _State):
    """Feasible range of the log gains (the laws' ranges): extrapolated steps are clipped to it."""
    ls, lam = _conicity_table(eng.contact_params, CONICITY_LINEARISATION)
    lo = np.concatenate([np.log(np.minimum(eng.c1, eng.c2)), np.full(4, np.log(lam.min())), np.full(4, np.log(1e-3))])
    hi = np.concatenate([np.log(np.maximum(eng.c1, eng.c2)), np.full(4, np.log(lam.max())), np.zeros(4)])
    return lo, hi


#: Anderson acceleration of the fixed-point iteration: memory, mixing, largest log-step.
ANDERSON_MEMORY = 4
ANDERSON_BETA = 0.5
MAX_LOG_STEP = 0.7


def _fixed_point(eng, st, level, failed, f, psd, max_iter=30, tol=2e-3):
    """Fixed point of the equivalents at one excitation level; returns (state, converged, failed, sig).

    Anderson acceleration (Walker & Ni 2011, SIAM J. Numer. Anal. 49:1715, "type II")
    on the log gains, per speed: the plain iteration overshoots where a gain
    feeds back strongly on its own amplitude (the steep equivalent conicity of
    a worn profile: more conicity, less wheelset amplitude, less conicity).
    A step into instability is halved back towards the last stable state.
    """
    nb = eng.nb
    x = _log_state(st)
    lo, hi = _log_bounds(eng, st)
    kb, kf = st.k_bump.copy(), st.k_flange.copy()
    x_good = x.copy()
    hist_x = [[] for _ in range(nb)]
    hist_f = [[] for _ in range(nb)]
    conv = np.zeros(nb, bool)
    back = np.zeros(nb, int)
    sig = np.full((nb, eng.m + 14), np.nan)
    for _ in range(max_iter):
        cur = _from_log(x, st, kb, kf)
        sig_i, stable = _rms(eng, cur, level, f, psd)
        unstable = ~stable & ~failed
        if unstable.any():
            x[unstable] = 0.5 * (x[unstable] + x_good[unstable])
            back[unstable] += 1
            for b in np.flatnonzero(unstable):
                hist_x[b], hist_f[b] = [], []
            failed = failed | (back > 6)
        ok = stable & ~failed
        sig = np.where(ok[:, None], sig_i, sig)
        x_good[ok] = x[ok]
        tgt = _targets(eng, np.where(np.isfinite(sig), sig, 1e-9))
        g = _log_state(tgt)
        res = g - x
        conv = ok & (np.max(np.abs(res), axis=1) < tol)
        kb = np.where(ok[:, None], 0.5 * kb + 0.5 * tgt.k_bump, kb)
        kf = np.where(ok[:, None], 0.5 * kf + 0.5 * tgt.k_flange, kf)
        for b in np.flatnonzero(ok & ~conv):
            hist_x[b].append(x[b].copy())
            hist_f[b].append(res[b].copy())
            hist_x[b], hist_f[b] = hist_x[b][-(ANDERSON_MEMORY + 1):], hist_f[b][-(ANDERSON_MEMORY + 1):]
            step = ANDERSON_BETA * res[b]
            if len(hist_f[b]) >= 2:
                dF = np.diff(np.array(hist_f[b]), axis=0).T
                dX = np.diff(np.array(hist_x[b]), axis=0).T
                gamma, *_ = np.linalg.lstsq(dF, res[b], rcond=None)
                step = ANDERSON_BETA * res[b] - (dX + ANDERSON_BETA * dF) @ gamma
            big = np.max(np.abs(step))
            if big > MAX_LOG_STEP:
                step *= MAX_LOG_STEP / big
            x[b] = np.clip(x[b] + step, lo, hi)
        if np.all(conv | failed):
            break
    return _from_log(x_good, st, kb, kf), conv, failed, sig


def _iterate(eng: _Engine, st: _State, warm: bool = False):
    """Equivalent-linear values at full excitation, by continuation in the excitation level.

    Returns (state, stable, converged, sig): a speed whose equivalent-linear
    vehicle loses stability on the way (no stationary Gaussian response: a
    limit cycle) is returned with ``stable = False``.
    """
    f = ITER_FREQ_HZ
    psd = eng.input_psd(f)
    nb = eng.nb
    failed = np.zeros(nb, bool)
    warm_ok = np.zeros(nb, bool)
    if warm:
        st1, conv1, fail1, sig1 = _fixed_point(eng, st, 1.0, failed.copy(), f, psd)
        warm_ok = conv1 & ~fail1
        if np.all(warm_ok):
            return st1, np.ones(nb, bool), conv1, sig1
    st = _initial_state(eng)
    conv = np.zeros(nb, bool)
    sig = None
    for level in CONTINUATION_LEVELS:
        st, conv, failed, sig = _fixed_point(eng, st, level, failed, f, psd)
    if warm_ok.any():   # speeds that converged from the reference state keep that solution
        st = _mix(st, st1, np.ones(nb), warm_ok)
        sig = np.where(warm_ok[:, None], sig1, sig)
        failed = failed & ~warm_ok
        conv = conv | warm_ok
    return st, ~failed, conv & ~failed, sig


def _sensor_rows(eng: _Engine, sensors) -> tuple[np.ndarray, np.ndarray]:
    """Displacement rows T (ns, N) at the sensor points, and gravity/tilt rows (ns, N)."""
    s, n, N = eng.sys, eng.n, eng.N
    t = np.zeros((len(sensors), N))
    g = np.zeros((len(sensors), N))
    for i, sm in enumerate(sensors):
        try:
            t[i, :n] = s.point_row(sm.body, sm.point_m, "y")
            tz = s.point_row(sm.body, sm.point_m, "z")
        except KeyError:
            raise ParameterError(f"sensor {sm.channel}: body {sm.body!r} is not a body of the model") from None
        if sm.tilt_rad:
            t[i, :n] = np.cos(sm.tilt_rad) * t[i, :n] + np.sin(sm.tilt_rad) * tz
        if sm.gravity_gain:
            roll = f"{sm.body}.roll"
            if roll in s.dof_names:
                g[i, s.index(roll)] = sm.gravity_gain * STANDARD_GRAVITY_MPS2 * np.cos(sm.tilt_rad)
    return t, g


def _flex_filter(sm: SensorModel, f: np.ndarray) -> np.ndarray:
    """``1 + sum gain (omega/omega_m)^2 / (1 - (omega/omega_m)^2 + 2 i zeta omega/omega_m)`` (base-excited local mode)."""
    out = np.ones(len(f), dtype=complex)
    for fm, zeta, gain in sm.flex:
        r = f / fm
        out += gain * r**2 / (1 - r**2 + 2j * zeta * r)
    return out


def respond(spec: ModelSpec, speeds_mps, freq_hz=None, pairs=(), warm: _State | None = None,
            return_state: bool = False):
    """Model spectra of the sensors at each speed.

    Parameters
    ----------
    spec : ModelSpec
    speeds_mps : array_like
        Speeds [m/s] (> 0).
    freq_hz : array_like, optional
        Output frequency grid [Hz] (default :data:`DEFAULT_FREQ_HZ`).
    pairs : sequence of (str, str)
        Sensor pairs whose cross-spectrum is returned.
    warm : optional
        Equivalent-linear state of a previous call at the same speeds (warm start).

    Returns
    -------
    ModelResponse (and the state if ``return_state``)
    """
    v = np.atleast_1d(np.asarray(speeds_mps, dtype=float))
    if v.size == 0 or np.any(~np.isfinite(v)) or np.any(v <= 0):
        raise ParameterError(f"model speeds must be positive, got {v}")
    f = DEFAULT_FREQ_HZ if freq_hz is None else np.asarray(freq_hz, dtype=float)
    eng = _Engine(spec, v)
    use_warm = warm is not None and warm.c_eq.shape == (eng.nb, eng.m)
    st, stable, converged, sig = _iterate(eng, warm if use_warm else _initial_state(eng), warm=use_warm)
    a = eng.state_matrices(st)
    lam, vec, vinv = eng.modal(a)
    stable = stable & (lam.real.max(axis=1) < -1e-6)
    t, g = _sensor_rows(eng, spec.sensors)
    rows = np.concatenate([t, g], axis=0)[None]
    y = eng.responses(lam, vec, vinv, eng.input_forces(st), rows, f)
    psd_in = eng.input_psd(f)
    w2 = (2 * np.pi * f) ** 2
    ns = len(spec.sensors)
    filt = np.array([_flex_filter(sm, f) for sm in spec.sensors])   # (ns, F)
    acc = {c: (-w2[None, None, :] * yc[:, :ns] + yc[:, ns:]) * filt[None] for c, yc in y.items()}
    psd = np.zeros((eng.nb, ns, len(f)))
    for c, yc in acc.items():
        psd += np.abs(yc) ** 2 * psd_in[c][:, None, :]
    psd += np.array([sm.noise_psd for sm in spec.sensors])[None, :, None]
    names = [sm.channel for sm in spec.sensors]
    csd = {}
    for a_name, b_name in pairs:
        i, j = names.index(a_name), names.index(b_name)
        csd[(a_name, b_name)] = sum(acc[c][:, i] * np.conj(acc[c][:, j]) * psd_in[c] for c in acc)
    psd[~stable] = np.nan
    notes = []
    for b in np.flatnonzero(~stable):
        notes.append(f"{v[b] * 3.6:.0f} km/h: the equivalent-linear vehicle is unstable (a limit cycle); "
                     "the spectral model does not apply at this speed")
    eq = {"damper_c_nspm": st.c_eq * eng.par[None], "conicity": st.lam, "creep_gain": st.s_creep,
          "bump_k_npm": st.k_bump, "flange_k_npm": st.k_flange}
    m = eng.m
    rms = {"piston_velocity_mps": sig[:, :m], "wheelset_rel_m": sig[:, m:m + 4], "bump_rel_m": sig[:, m + 12:m + 14]}
    resp = ModelResponse(v, f, tuple(names), psd, csd, stable, converged, lam, eq, rms, tuple(notes))
    return (resp, st) if return_state else resp
