"""The time-simulation stage: the before/after comparison, and fitting the best candidates by simulation.

The spectral model ranks the candidates fast, but it cannot follow what acts
only at large amplitude or in a limit cycle (notes §10.8): a yaw damper that
unloads during carbody hunting is invisible to its equivalent-linear
response.  So the nonlinear time simulation (:mod:`carsway.diagnose.simbackend`)
decides, in three batches:

1. **scan** - for each candidate chosen (the best by spectral BIC and the
   ones the collapse tests point to, :func:`_choose`) its first parameter is
   scanned over its whole range (``SCAN_POINTS`` log-spaced values, the
   others at the spectral estimate), in the speed bins where the baseline
   differs significantly plus a reference bin;
2. **local design** - around the scan optimum of the best ``max_candidates``
   structures, the centre, one step either side along each parameter and the
   corners of the 3 x 3 grid for each pair of parameters; a full quadratic
   ``chi^2(d) = c + g.d + d.H.d / 2`` (cross terms included: a mechanism's
   parameters are often correlated, like a yaw damper's unloading velocity and
   second-stage damping) is fitted by least squares and minimised within 1.5
   steps, which gives the refined estimate and, from ``H^-1``, the marginal
   standard deviations (``Delta chi^2 = s^2`` with ``s^2 = max(1, chi^2_min / dof)``);
3. **finals** - the baseline ("before"), the re-tuned baseline, and each
   refined candidate at its estimate and one step either side along the
   design's valley (the direction of least curvature of ``H``), in every speed
   bin with longer segments; the vertex of the parabola through the three is
   simulated too when it falls between them (so the estimate is not quantised
   to the step), and the best point is the fit; then the pair of the two best.
   The verdict rules (:mod:`carsway.diagnose.verdict`) are applied to these.

Variants of one batch share one track realisation (common random numbers);
sensor-side mechanisms (local modes, accelerometer effects) are applied to
the simulated signals and cost no extra simulation.  Held-out score: the
local-design optimum from the even speed bins is scored on the odd ones and
the reverse.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from carsway.diagnose.catalogue.base import Mechanism, ParamSpec
from carsway.diagnose.config import SCAN_FRACTION  # the scan runs shorter segments than the local design
from carsway.diagnose.fit import FitResult, model_parameters
from carsway.diagnose.predict import Structure, noise_vector, parameter_specs, start_theta
from carsway.diagnose.residuals import amplitude_contrast, residual_map
from carsway.diagnose.simbackend import SimulationPredictor, simulation_available
from carsway.diagnose.trackfit import profile_track
from carsway.diagnose.challenge import challenge, retune_check, screen_bins, with_retune
from carsway.diagnose.verdict import challenge_wanted, decide, reference, retune_fits, retune_wanted, spectral_gain

#: Design step in internal units (log for positive parameters: a factor exp(0.4) = 1.5).
LOG_STEP = 0.4
LINEAR_STEP_FRACTION = 0.15
SCAN_POINTS = 4
#: Vehicle-changing candidates scanned (ranked by spectral BIC and by the signature, alternately).  Five is
#: every vehicle-changing mechanism the simulation can express (unloading, series stiffness, conicity, creep
#: saturation, bump stop); a scan costs 9 short variants in the design bins.  With 4 (until stop 19) creep
#: saturation, which the equivalent-linear spectral model ranks last (it cannot follow the saturation) and
#: whose signature is weak, was left out in 3 of the sixth twin run's first 4 creep cases.
MAX_SCANNED = 5
SECOND_FRACTIONS = (0.1, 0.4, 0.7)


def _mech_specs(structure: Structure, params, channels):
    keys = tuple(m.key + "." for m in structure.mechanisms)
    return [s for s in parameter_specs(structure, params, channels) if s.name.startswith(keys)]


def _scan(specs, centre: dict, n: int = SCAN_POINTS) -> list[dict]:
    """``n`` values of the first parameter over its range, times two of the second (at 15 % and 60 % of its range)."""
    lo, hi = specs[0].bounds_internal()
    seconds = [None]
    if len(specs) > 1:
        l2, h2 = specs[1].bounds_internal()
        seconds = [specs[1].from_internal(l2 + f * (h2 - l2)) for f in SECOND_FRACTIONS]
    out = []
    for u in np.linspace(lo, hi, n + 2)[1:-1]:
        for v2 in seconds:
            th = dict(centre)
            th[specs[0].name] = specs[0].from_internal(float(u))
            if v2 is not None:
                th[specs[1].name] = v2
            out.append(th)
    return out


def _step(s) -> float:
    return LOG_STEP if s.log else LINEAR_STEP_FRACTION * (s.hi - s.lo)


def _offset(specs, centre: dict, steps) -> dict:
    """``centre`` moved by ``steps`` (design steps per parameter), clipped to the bounds."""
    th = dict(centre)
    for s, k in zip(specs, steps):
        if k:
            lo, hi = s.bounds_internal()
            th[s.name] = s.from_internal(float(np.clip(s.to_internal(s.clip(centre[s.name])) + k * _step(s), lo, hi)))
    return th


def _design(specs, centre: dict, cross: bool = False) -> list[dict]:
    """Centre and one step either side along each parameter; with ``cross``, also diagonal points.

    The diagonal points let a full quadratic (with cross terms) be fitted: the parameters of one mechanism
    are often correlated (a lower unloading velocity with a stiffer second stage gives nearly the same
    equivalent damping, notes §11 #1), and an axis design would then move both the wrong way.  Two
    parameters get the four corners of the 3 x 3 grid; more get two corners per pair.
    """
    k = len(specs)
    pts = [dict(centre)]
    for i in range(k):
        for sgn in (-1, 1):
            pts.append(_offset(specs, centre, [sgn if j == i else 0 for j in range(k)]))
    if cross and k >= 2:
        corners = ((1, 1), (-1, -1), (1, -1), (-1, 1)) if k == 2 else ((1, 1), (1, -1))
        for i in range(k):
            for j in range(i + 1, k):
                for a, b in corners:
                    pts.append(_offset(specs, centre, [a if m == i else b if m == j else 0 for m in range(k)]))
    return pts


def _chi2(rec, feats, stable, th, config, mask, bins=None, profile=True):
    """chi^2 of the band levels plus the amplitude contrasts (residuals.amplitude_contrast) on ``mask``.

    With ``profile`` the track level and slope are first fitted on all of ``mask``
    (:func:`carsway.diagnose.trackfit.profile_track`), also when ``bins`` selects a part of it.
    """
    if profile:
        feats, th = profile_track(rec, feats, th, config, mask)
    rm = residual_map(rec, feats, config.floor_db, config.significance, stable=stable,
                      noise_psd=noise_vector(th, rec.channels))
    z = np.where(rm.valid, rm.z, 0.0)
    m = mask & rm.valid
    if bins is not None:
        sel = np.zeros(m.shape[0], bool)
        sel[bins] = True
        m = m & sel[:, None, None]
    zc = amplitude_contrast(rec, feats, m, config.floor_db)
    have = np.isfinite(zc)
    return float(np.sum(z[m] ** 2) + np.sum(zc[have] ** 2)), int(m.sum() + have.sum()), rm


def _quadratic_optimum(specs, pts, chi2):
    """Separable quadratic fit of chi^2 over the axis design; optimum (internal units) and curvatures."""
    centre_u = np.array([s.to_internal(s.clip(pts[0][s.name])) for s in specs])
    u_opt = centre_u.copy()
    curv = np.full(len(specs), np.nan)
    c0 = chi2[0]
    for i, s in enumerate(specs):
        cm, cp = chi2[1 + 2 * i], chi2[2 + 2 * i]
        um = s.to_internal(pts[1 + 2 * i][s.name]) - centre_u[i]
        up = s.to_internal(pts[2 + 2 * i][s.name]) - centre_u[i]
        if abs(um) < 1e-12 or abs(up) < 1e-12 or abs(um - up) < 1e-12:
            continue
        a, b = np.linalg.solve(np.array([[um, um * um], [up, up * up]]), np.array([cm - c0, cp - c0]))
        lo, hi = s.bounds_internal()
        span = 1.5 * max(abs(um), abs(up))
        if b > 1e-9:
            d = float(np.clip(-a / (2 * b), -span, span))
            curv[i] = b
        elif min(cm, cp) < c0:  # no minimum inside: go to the better side
            d = float(np.sign(um if cm < cp else up) * span)
        else:
            d = 0.0
        u_opt[i] = float(np.clip(centre_u[i] + d, lo, hi))
    return u_opt, curv


def _full_quadratic_optimum(specs, pts, chi2):
    """Optimum of a full quadratic (cross terms included) fitted by least squares to a design with corners.

    In design-step units ``d``: ``chi^2 = c + g.d + d.H.d / 2``, minimised within 1.5 steps in every
    parameter (a trust region: the quadratic is only fitted within one step).  Returns
    the optimum (internal units), effective curvatures ``1 / (2 (H^-1)_ii)``, so that ``sqrt(s^2 / b_i)``
    is the *marginal* standard deviation (the correlated parameter's spread included; Press et al.,
    Numerical Recipes 3rd ed. §15.6); NaN where ``H`` is not positive definite.  Falls back to the
    separable fit when the design has no corners.  The third value is the valley: the direction of least
    curvature of ``H``, along which the finals' line runs (the first parameter's axis without corners).
    """
    k = len(specs)
    n_coef = 1 + 2 * k + k * (k - 1) // 2
    if k < 2 or len(pts) < n_coef + 1:
        return (*_quadratic_optimum(specs, pts, chi2), _axis(k))
    h = np.array([_step(s) for s in specs])
    u0 = np.array([s.to_internal(s.clip(pts[0][s.name])) for s in specs])
    d = np.array([[(s.to_internal(p[s.name]) - u0[i]) / h[i] for i, s in enumerate(specs)] for p in pts])
    pairs = [(i, j) for i in range(k) for j in range(i + 1, k)]
    X = np.column_stack([np.ones(len(pts)), d, d ** 2] + [d[:, i] * d[:, j] for i, j in pairs])
    coef, *_ = np.linalg.lstsq(X, np.asarray(chi2, float), rcond=None)
    g = coef[1:1 + k]
    H = np.diag(2.0 * coef[1 + k:1 + 2 * k])
    for (i, j), c in zip(pairs, coef[1 + 2 * k:]):
        H[i, j] = H[j, i] = c
    # minimum of the fitted quadratic over the trust region |d_i| <= 1.5 (a grid: exact enough for a
    # quadratic fitted with one-step spacing, and correct also where H is indefinite - a valley that
    # leaves the design - where a Newton step would head for the saddle)
    axis = np.linspace(-1.5, 1.5, 31 if k <= 3 else 7)
    grid = np.stack(np.meshgrid(*([axis] * k), indexing="ij"), axis=-1).reshape(-1, k)
    q = grid @ g + 0.5 * np.einsum("ni,ij,nj->n", grid, H, grid)
    step = grid[int(np.argmin(q))]
    u_opt = u0 + step * h
    for i, s in enumerate(specs):
        lo, hi = s.bounds_internal()
        u_opt[i] = float(np.clip(u_opt[i], lo, hi))
    curv = np.full(k, np.nan)
    try:
        np.linalg.cholesky(H)
        curv = 1.0 / (2.0 * np.diag(np.linalg.inv(H)) * h ** 2)     # per internal unit squared
    except np.linalg.LinAlgError:
        pass
    return u_opt, curv, _valley(H)


def _axis(k: int) -> np.ndarray:
    e = np.zeros(k)
    e[0] = 1.0
    return e


def _valley(H) -> np.ndarray:
    """Direction (design-step units, largest component 1, first non-zero component positive) of least curvature."""
    w, v = np.linalg.eigh(H)
    e = v[:, int(np.argmin(w))]
    e = e / np.max(np.abs(e))
    first = e[np.flatnonzero(np.abs(e) > 1e-9)[0]]
    return e * np.sign(first)


def _bootstrap_sd(spec, pts, per_bin, n_boot: int = 200, seed: int = 0) -> float:
    """Standard deviation (internal units) of the line optimum over bootstrap resamples of the speed bins."""
    rng = np.random.default_rng(seed)
    nb = per_bin.shape[1]
    if nb < 3:
        return float("nan")
    opt = []
    for _ in range(n_boot):
        pick = rng.integers(0, nb, nb)
        u, _ = _quadratic_optimum([spec], pts, per_bin[:, pick].sum(axis=1))
        opt.append(u[0])
    return float(np.std(opt))


def _theta_at(specs, base: dict, u) -> dict:
    th = dict(base)
    for s, x in zip(specs, u):
        th[s.name] = s.from_internal(x)
    return th


def _fit_result(structure, th, sd, chi2, n, k, cv, rm, feats, stable, mask, note) -> FitResult:
    lsd = float(np.sqrt(np.mean(np.where(rm.valid, rm.r_db, 0.0)[mask & rm.valid] ** 2))) if n else float("nan")
    return FitResult(structure, th, sd, chi2, n, k, chi2 + k * np.log(max(n, 2)), cv, lsd, rm, feats, stable,
                     True, note, "simulation", misfit_db=rm.misfit_db(mask))


#: The coordinate along a finals line, in design steps (the line's points are at t = 0, -1, +1).
_T = ParamSpec("t", "step", -10.0, 10.0, 0.0, False)
_T_PTS = [{"t": 0.0}, {"t": -1.0}, {"t": 1.0}]


def _line_vertices(sim, rec, config, mask, res, lines) -> dict:
    """Simulate the vertex of each final line's parabola when it lies between the line's points.

    The line runs along the design's valley (``_full_quadratic_optimum``).  Returns ``{line index: [row]}``
    with rows shaped like the finals' (structure, theta, chi2, n, residual map, features, stable); lines
    whose parabola is not convex, or whose vertex is within 0.15 steps of a simulated point, get none.
    """
    want = []
    for li, (c, specs, pts, curv, cv, i0, valley) in enumerate(lines):
        if not specs or len(pts) != 3:
            continue
        chis = np.array([r[2] for r in res[i0:i0 + 3]])
        t, cl = _quadratic_optimum([_T], _T_PTS, chis)
        if np.isfinite(cl[0]) and cl[0] > 0 and -1.0 < t[0] < 1.0 and min(abs(t[0] - x) for x in (-1, 0, 1)) > 0.15:
            want.append((li, (c.structure, _offset(specs, pts[0], t[0] * valley))))
    if not want:
        return {}
    rows = _final_rows(sim, rec, config, mask, [item for _, item in want])
    out = {}
    for (li, _), row in zip(want, rows):
        out.setdefault(li, []).append(row)
    return out


def _final_rows(sim, rec, config, mask, items) -> list[tuple]:
    """Simulate ``(structure, theta)`` items at the finals' length: rows (structure, theta, chi2, n, map, features, stable)."""
    ff = sim.features_many(items, segment_s=config.sim_segment_s)
    rows = []
    for (st, th), (fs, stab) in zip(items, ff):
        fs, th = profile_track(rec, fs, th, config, mask)
        rows.append((st, th) + _chi2(rec, fs, stab, th, config, mask, profile=False) + (fs, stab))
    return rows


def _changes_track(c) -> bool:
    return any(type(m).track is not Mechanism.track for m in c.structure.mechanisms)


def _choose(cands, config, notes, sig, cap: int | None = None) -> list:
    """Candidates to fit by simulation.

    The spectral model can miss what acts only at large amplitude or in a limit cycle (notes §10.8), so
    its ranking is not trusted alone: the best by spectral BIC and the most plausible by the collapse
    tests' signature are taken in turn, up to ``MAX_SCANNED`` vehicle-changing candidates (today all of
    them: the order matters only for a catalogue that outgrows the cap); sensor-side
    candidates (local modes, accelerometer effects) cost no simulation and are always taken.  Track-shape
    candidates need a track realisation per variant (one simulation call each); they keep their spectral
    estimate and are simulated in the finals only.  ``cap``: another ``MAX_SCANNED`` (the one an older
    diagnosis was made with, for ``benchmarks/twin_suite.py --losses``).
    """
    cap = MAX_SCANNED if cap is None else cap
    simulable = [c for c in cands if all(m.simulated for m in c.structure.mechanisms)]
    for c in cands:
        if c not in simulable:
            notes.append(f"{c.key}: not expressible in the time simulation (no force input); judged by the "
                         "spectral model only")
    pool = [c for c in simulable if not _changes_track(c)]
    # only the vehicle-changing candidates count against the cap: until stop 18 a sensor-side one ranked
    # among the first took a place, and mechanism-7035 (creep saturation, 7.2 dB beyond noise) lost the
    # scan to a flexible mode that would have been scanned anyway
    vehicle = [c for c in pool if not _sensor_side(c)]
    by_bic = sorted(vehicle, key=lambda c: c.bic)
    by_sig = sorted(vehicle, key=lambda c: -max(m.plausibility(sig or {}) for m in c.structure.mechanisms))
    chosen = []
    for a, b in zip(by_bic, by_sig):
        for c in (a, b):
            if c not in chosen and len(chosen) < cap:
                chosen.append(c)
    # sensor-side mechanisms share the vehicle's simulation (simbackend.features_many): always scanned
    return chosen + [c for c in pool if _sensor_side(c)]


def _retuned_as(c: FitResult, ref: FitResult, params, channels) -> FitResult:
    """Candidate ``c`` with the whole re-tune of ``ref`` (its re-tuned values and their sd).  ``chi2`` and
    ``bic`` stay the spectral fit's, recounted."""
    st = Structure(mechanisms=c.structure.mechanisms, retune=tuple(ref.structure.retune))
    th = {k: v for k, v in c.theta.items() if not k.startswith("retune.")}
    sd = {k: v for k, v in c.sd.items() if not k.startswith("retune.")}
    th.update({k: v for k, v in ref.theta.items() if k.startswith("retune.")})
    sd.update({k: v for k, v in ref.sd.items() if k.startswith("retune.")})
    k = model_parameters(st, params, channels)
    return replace(c, structure=st, theta=th, sd=sd, n_params=k, bic=c.chi2 + k * np.log(max(c.n_cells, 2)))


def _retune_variants(dsim, rec, config, dmask, chosen, scan_best, params, ref, notes) -> list:
    """Which re-tune each scanned candidate goes on with: as the spectral stage fitted it, or with the
    whole re-tune of ``ref`` (the re-tuned baseline it is compared with; None where the baseline is the
    reference, and then nothing changes) - whichever is lower in BIC at its scan optimum, simulated in one
    batch of the scan's length (``chosen`` is changed in place; returns ``scan_best`` to match).

    The spectral candidates keep the first ``diagnosis.CANDIDATE_RETUNE`` (three) of the reference's four
    re-tuned values (their fits move the mechanism only), which nests neither the re-tuned baseline nor
    the file.  In the ninth twin run that hid a mechanism: mechanism-10034 (conicity 0.0114) lost the
    creep reduction to 0.57 that stood in for the low conicity, simulated 93 in BIC worse than the
    re-tuned baseline, and rule 13 said "nothing is missing", moderate; with the reference's four values
    the same conicity was 164 better than it, on the file's values 116 better (one track realisation).
    Not on the file's values as a third variant (tried, stop 23): the README's unloading twin, whose
    reference is the baseline, took them (three parameters fewer, 15 lower in the scan's BIC), fitted the
    unloading at 3.0 mm/s (truth 4.0) and failed the held-out test of rule 2 that its spectral variant
    passes - unexplained.
    """
    n = max(int(dmask.sum()), 2)
    alts = []
    for i, (chi, j, th) in enumerate(scan_best if ref is not None else ()):
        a = _retuned_as(chosen[j], ref, params, rec.channels)
        if a.structure.retune != chosen[j].structure.retune:
            mech = {k: v for k, v in th.items() if not k.startswith("retune.")}
            alts.append((i, a, {**mech, **{k: v for k, v in a.theta.items() if k.startswith("retune.")}}))
    if not alts:
        return scan_best
    feats = dsim.features_many([(a.structure, th) for _, a, th in alts], segment_s=SCAN_FRACTION * config.sim_design_s)
    best = {i: (chi + chosen[j].n_params * np.log(n), None) for i, (chi, j, _) in enumerate(scan_best)}
    for (i, a, th), (fs, stab) in zip(alts, feats):
        chi = _chi2(rec, fs, stab, th, config, dmask)[0]
        if chi + a.n_params * np.log(n) < best[i][0]:
            best[i] = (chi + a.n_params * np.log(n), (float(chi), a, th))
    out, moved = [], []
    for i, (chi, j, th) in enumerate(scan_best):
        if best[i][1] is None:
            out.append((chi, j, th))
            continue
        chi_a, a, th_a = best[i][1]
        chosen[j] = a
        out.append((chi_a, j, th_a))
        moved.append(a.key)
    if moved:
        notes.append("fitted by simulation with the re-tuned baseline's whole re-tune, not the spectral fit's "
                     f"part of it (lower BIC in the scan): {', '.join(moved)}")
    return out


#: How the message of :func:`_retune_final`'s model starts (the report's summary reads it).
RETUNE_FINAL = "re-tuned baseline with "


def _retune_final(sim, rec, config, mask, params, ref, ch) -> FitResult:
    """The model after a rule-12 or rule-13 verdict (:func:`carsway.diagnose.verdict.retune_fits`): the
    reference with the check's parameter at its grid value, simulated on the finals' track in every speed
    bin, so that the misfit after, the overlays and the improved vehicle file describe the one model
    (until stop 23 they showed the reference, whose misfit the re-tune had been chosen to remove)."""
    d = ch["parameter"]
    st = with_retune(ref, d)
    th = {**ref.theta, f"retune.{d}": ch["value"]}
    st, th, chi2, n, rm, fs, stab = _final_rows(sim, rec, config, mask, [(st, th)])[0]
    return _fit_result(st, th, dict(ref.sd), chi2, n, model_parameters(st, params, rec.channels), float("nan"),
                       rm, fs, stab, mask, f"{RETUNE_FINAL}{d} {ch['x']:+g} stated uncertainties, simulated")


def _check_note(ch: dict, retuned: bool, named: bool) -> str:
    """The second-track check in one line: a name against its reference and re-tunes, or the re-tunes alone."""
    def by(x, what):
        return f"{'lower' if x >= 0 else 'higher'} by {abs(x):.1f} than {what}"

    ref = "the re-tuned baseline" if retuned else "the baseline"
    n = ch["items"] - 2
    if not np.isfinite(ch["margin"]):
        return (f"second-track check (rules 11-13): {ch['named']} has a BIC " + by(ch["gain"], ref)
                + " (no re-tune parameter to set against it)")
    best = f"{ch['parameter']} {ch['x']:+g} u"
    if named:
        return (f"second-track check (rules 11, 12): {ch['named']} has a BIC " + by(ch["gain"], ref) + " and "
                + by(ch["margin"], f"the best of {n} simulated re-tunes") + f" ({best})")
    how = (f" ({ch['segment_s']:g} s in {len(ch['bins'])} speed bin(s))" if ch.get("segment_s") and ch.get("bins")
           else "")
    run = ch.get("runner_up")
    other = (f"; the best of another parameter, {run['parameter']} {run['x']:+g} u, "
             + by(ch["reference_bic"] - run["bic"], ref)) if run else ""
    est = ch.get("estimate") or {}
    at = (f", estimated {est['x']:+.2f} +- {est['sd_x']:.2f} u between the grid points"
          if est.get("parameter") == ch["parameter"] else "")
    return (f"second-track check (rule 13): the best of {n} simulated re-tunes{how}, "
            f"{best}{at}, has a BIC " + by(ch["reference_bic"] - ch["challenger_bic"], ref) + other)


def _sensor_side(c) -> bool:
    return all(type(m).vehicle is Mechanism.vehicle for m in c.structure.mechanisms)


def simulate_and_refine(params, layout, rec, config, mask, nuis, ref, verdict, cands, pairs, titles, notes,
                        sim: SimulationPredictor | None = None, sig: dict | None = None, retune_names=()):
    """Fit the chosen candidates by simulation and decide.

    ``retune_names``: the most influential file parameters (the spectral sensitivity ranking,
    ``challenge.MAX_CHALLENGE`` of them), which challenge a name in rules 11 and 12
    (:mod:`carsway.diagnose.challenge`).

    Returns ``(verdict, before, final, candidates, pairs, decision)`` or None without the simulation;
    ``decision`` holds what :func:`carsway.diagnose.verdict.decide` was given (``Diagnosis.decision``).
    """
    if not simulation_available():
        notes.append("the time simulation is not available; the verdict rests on the spectral model alone")
        return None
    sim = sim or SimulationPredictor(params, layout, rec, config)
    track_keys = ("track.level", "track.slope") + tuple(f"noise.{c}" for c in rec.channels)
    common = {k: ref.theta[k] for k in track_keys if k in ref.theta}
    # the re-tuned baseline is simulated only if re-tuning helped the spectral model clearly
    has_retune = ref is not nuis and nuis.bic - ref.bic > 10.0
    chosen = _choose(cands, config, notes, sig)
    ok_bins = np.flatnonzero(mask.any(axis=(1, 2)))
    design_bins = screen_bins(nuis, mask)
    dsim = SimulationPredictor(params, layout, rec, config, bins=design_bins)
    dmask = np.zeros_like(mask)
    dmask[design_bins] = mask[design_bins]
    # --- 1: scan of each candidate's first parameter ---------------------------------------------------
    items, owner = [], []
    for j, c in enumerate(chosen):
        specs = _mech_specs(c.structure, params, rec.channels)
        centre = {**c.theta, **common}
        pts = [centre] + _scan(specs, centre)
        items += [(c.structure, th) for th in pts]
        owner += [j] * len(pts)
    feats = dsim.features_many(items, segment_s=SCAN_FRACTION * config.sim_design_s) if items else []
    scan_best = []
    for j, c in enumerate(chosen):
        idx = [i for i, o in enumerate(owner) if o == j]
        chi = [_chi2(rec, feats[i][0], feats[i][1], items[i][1], config, dmask)[0] for i in idx]
        b = idx[int(np.argmin(chi))]
        scan_best.append((float(np.min(chi)), j, items[b][1]))
    scan_best = _retune_variants(dsim, rec, config, dmask, chosen, scan_best, params, ref if has_retune else None,
                                 notes)
    scan_best.sort(key=lambda t: t[0] + chosen[t[1]].n_params * np.log(max(int(dmask.sum()), 2)))
    # --- 2: local design around the best structures' scan optima ---------------------------------------------
    top = scan_best[:config.max_candidates]
    items, owner = [], []
    for _, j, th in top:
        specs = _mech_specs(chosen[j].structure, params, rec.channels)
        pts = _design(specs, th, cross=True)
        items += [(chosen[j].structure, p) for p in pts]
        owner += [j] * len(pts)
    feats = dsim.features_many(items, segment_s=config.sim_design_s) if items else []
    d_ok = np.flatnonzero(dmask.any(axis=(1, 2)))
    refined = []
    for _, j, _ in top:
        c = chosen[j]
        specs = _mech_specs(c.structure, params, rec.channels)
        idx = [i for i, o in enumerate(owner) if o == j]
        pts = [items[i][1] for i in idx]
        chi = np.array([_chi2(rec, feats[i][0], feats[i][1], items[i][1], config, dmask)[0] for i in idx])
        u_opt, curv, valley = _full_quadratic_optimum(specs, pts, chi)
        cv_tot, cv_n = 0.0, 0
        for train, test in ((d_ok[0::2], d_ok[1::2]), (d_ok[1::2], d_ok[0::2])):
            if len(train) == 0 or len(test) == 0:
                continue
            ch_tr = np.array([_chi2(rec, feats[i][0], feats[i][1], items[i][1], config, dmask, train)[0] for i in idx])
            u_tr, _, _ = _full_quadratic_optimum(specs, pts, ch_tr)
            near = int(np.argmin([np.sum((np.array([s.to_internal(p[s.name]) for s in specs]) - u_tr) ** 2)
                                  for p in pts]))
            c_te, n_te, _ = _chi2(rec, feats[idx[near]][0], feats[idx[near]][1], pts[near], config, dmask, test)
            cv_tot += c_te
            cv_n += n_te
        refined.append((c, specs, _theta_at(specs, pts[0], u_opt), curv, cv_tot / cv_n if cv_n else float("nan"),
                        valley))
    # --- 3: finals in every bin ----------------------------------------------------------------------------
    # each refined candidate at its estimate and one step either side along the design's valley (longer
    # segments, every bin), plus the vertex of their parabola: the best point is the fit, the parabola
    # and a bootstrap over speed bins its uncertainty
    base_th = {**start_theta(Structure(), params, rec.channels, nuis.theta), **common}
    final_items = [(Structure(), base_th)]
    if has_retune:
        final_items.append((ref.structure, {**ref.theta, **common}))
    lines = []
    for c, specs, th, curv, cv, valley in refined:
        pts = [th, _offset(specs, th, -valley), _offset(specs, th, valley)]
        lines.append((c, specs, pts, curv, cv, len(final_items), valley))
        final_items += [(c.structure, p) for p in pts]
    track_cands = [c for c in cands if _changes_track(c) and all(m.simulated for m in c.structure.mechanisms)]
    if track_cands:
        tc = min(track_cands, key=lambda c: c.bic)
        th = {**tc.theta, **{k: v for k, v in common.items() if not k.startswith("track.")}}
        lines.append((tc, [], [th], np.array([]), tc.cv, len(final_items), np.array([])))
        final_items.append((tc.structure, th))
    res = _final_rows(sim, rec, config, mask, final_items)
    k_nuis = model_parameters(Structure(), params, rec.channels)
    st, th, chi2, n, rm, fs, stab = res[0]
    before = _fit_result(st, th, {}, chi2, n, k_nuis, nuis.cv, rm, fs, stab, mask, "baseline, simulated")
    retuned = None
    if has_retune:
        st, th, chi2, n, rm, fs, stab = res[1]
        retuned = _fit_result(st, th, ref.sd, chi2, n, ref.n_params, ref.cv, rm, fs, stab, mask,
                              "re-tuned baseline, simulated")
    # the vertex of each line's parabola, simulated too where it falls between the points: the best of three
    # alone would quantise the estimate to the line's step (a factor 1.5)
    extra_rows = _line_vertices(sim, rec, config, mask, res, lines)
    sim_cands = []
    for li, (c, specs, pts, curv, cv, i0, valley) in enumerate(lines):
        rows = res[i0:i0 + len(pts)]
        chis = np.array([r[2] for r in rows])
        cand_rows = rows + extra_rows.get(li, [])
        best = int(np.argmin([r[2] for r in cand_rows]))
        st, th, chi2, n, rm, fs, stab = cand_rows[best]
        s2 = max(1.0, chi2 / max(1, n - c.n_params))
        sd = dict(c.sd)
        for s, b in zip(specs[1:], curv[1:]):
            if np.isfinite(b) and b > 0:
                sdu = float(np.sqrt(s2 / b))
                sd[s.name] = th[s.name] * sdu if s.log else sdu
        if len(pts) == 3:
            _, cl = _quadratic_optimum([_T], _T_PTS, chis)
            sdt = float(np.sqrt(s2 / cl[0])) if np.isfinite(cl[0]) and cl[0] > 0 else float("nan")
            # the curvature ignores the simulation's own scatter: take the larger of it and the spread of the
            # optimum over speed bins resampled with replacement (bootstrap)
            # the rows' features are profiled already (_final_rows)
            per_bin = np.array([[_chi2(rec, r[5], r[6], r[1], config, mask, [b], profile=False)[0]
                                 for b in ok_bins] for r in rows])
            sdt = float(np.nanmax([sdt, _bootstrap_sd(_T, _T_PTS, per_bin)]))
            # along the valley each parameter moves by valley_i design steps per unit of t
            for s, e in zip(specs, valley):
                if np.isfinite(sdt) and abs(e) > 1e-9:
                    sdu = abs(e) * _step(s) * sdt
                    if s.name in sd and np.isfinite(sd[s.name]):
                        prev = sd[s.name] / th[s.name] if s.log else sd[s.name]
                        sdu = max(sdu, prev)
                    sd[s.name] = th[s.name] * sdu if s.log else sdu
        sim_cands.append(_fit_result(st, th, sd, chi2, n, c.n_params, cv, rm, fs, stab, mask,
                                     "fitted by simulation (scan, design, valley line)" if specs else
                                     "spectral estimate, simulated"))
    # --- the pair of the two best vehicle candidates, when one is not enough -------------------------------
    sim_pairs = []
    veh = sorted([c for c in sim_cands if not _changes_track(c)], key=lambda c: c.bic)
    if len(veh) >= 2:
        ca, cb = veh[0], veh[1]
        st = Structure(mechanisms=ca.structure.mechanisms + cb.structure.mechanisms, retune=ca.structure.retune)
        th = {**ca.theta, **{k: v for k, v in cb.theta.items() if k.startswith(cb.structure.key + ".")}}
        st, th, chi2, n, rm, fs, stab = _final_rows(sim, rec, config, mask, [(st, th)])[0]
        k = model_parameters(st, params, rec.channels)
        sim_pairs.append(_fit_result(st, th, {**ca.sd, **cb.sd}, chi2, n, k, float("nan"), rm, fs, stab, mask,
                                     "pair of the two best, simulated"))
    # rule 10: the spectral stage's evidence that a mechanism is needed (re-tune and candidates fitted alike)
    gain = spectral_gain(nuis, ref if ref is not nuis else None, cands)
    # the spectral verdict's mis-set parameters, and its re-tune's moves that rule 15 did not call so there
    mis = tuple(verdict.mis_set) + tuple(getattr(verdict, "moved", ()))
    decision = {"baseline": before, "retuned": retuned, "candidates": tuple(sim_cands), "pairs": tuple(sim_pairs),
                "mis_set": mis, "titles": dict(titles), "signature": sig, "spectral_gain": gain}
    v = decide(before, retuned, sim_cands, sim_pairs, mis, titles, params=params, signature=sig,
               spectral_gain=gain)
    checked_s = 0.0
    if challenge_wanted(v) or retune_wanted(v):
        # rules 11-13: the name (or the unexplained reference) once more, in a batch of its own on a second
        # track, against simulated re-tunes
        against = reference(before, retuned)
        named = v.outcome == "mechanism"
        ch = (challenge(sim, rec, config, mask, params, against, v.best, retune_names) if named else
              retune_check(sim, rec, config, mask, params, against, retune_names, design_bins))
        if ch:
            decision["challenge"] = ch
            checked_s = ch["simulated_s"]
            v = decide(**decision, params=params)
            notes.append(_check_note(ch, against is retuned, named))
    spectral_best = min(cands, key=lambda c: c.bic).key if cands else None
    if v.outcome == "mechanism" and spectral_best and spectral_best not in [m.key for m in v.best.structure.mechanisms]:
        notes.append(f"the simulation reordered the candidates: the spectral model preferred {spectral_best}")
    v = replace(v, reasons=v.reasons + tuple(f"spectral: {r}" for r in verdict.reasons))
    final = v.best if v.best is not None else before
    if retune_fits(v, decision.get("challenge")):
        final = _retune_final(sim, rec, config, mask, params, reference(before, retuned), decision["challenge"])
    notes.append(f"time simulation: {sim.member_seconds + dsim.member_seconds + checked_s:.0f} s simulated "
                 f"({dsim.n_evals} scan/design variants in {len(design_bins)} speed bins, {sim.n_evals} models "
                 f"in {len(sim.bins)} speed bins)")
    return v, before, final, sim_cands, sim_pairs, decision
