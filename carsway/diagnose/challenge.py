"""Rule 11's check: a name made by simulation against a re-tune fitted by simulation, on a second track.

In the simulation stage (:mod:`carsway.diagnose.refine`) the candidates are fitted (scan, local design,
valley line) while the re-tuned baseline is only simulated at the spectral model's values.  A candidate
can then win by what a re-tune fitted in the simulation would have gained: the fourth twin-suite run
(seeds 6000-6103) named "conicity" with high confidence on two recordings whose only error was a carbody
yaw inertia 15-17 % above the file's value - both lower the speed at which the kinematic frequency meets
the carbody yaw frequency.  And the simulated features carry the noise of one track realisation: on the
branch ``sim-retune2`` a wrong parameter beat the true one at its true value by 43 in chi^2 on one
realisation and lost by 5 on the next.

So before a name made by simulation keeps high or moderate confidence it is checked once more, in one
batch of its own on a second track realisation (the configuration's seed plus ``SEED_OFFSET``):

* the reference it was named against (:func:`carsway.diagnose.verdict.reference`, as simulated);
* the named structure at its fitted values;
* the challengers: the reference with one of the re-tune's parameters (the spectral sensitivity ranking,
  :func:`carsway.diagnose.retune.sensitivity`) set to ``file value * (1 + u)^x`` for ``x`` in
  ``STEPS`` stated uncertainties (inside the re-tune's bounds ``value (1 +- 2u)^+-1``).  A grid, not a
  fit: its best point is an upper bound of what a re-tune fitted there would reach.

One batch, so every item shares one internal step (the batch's smallest; ``simulation._step_limit``)
and one track realisation: the comparisons are like with like.  The verdict rule
(:func:`carsway.diagnose.verdict.decide`, rule 11) reads the result: the named structure must improve
on the reference and on every challenger by ``DELTA_BIC_NAME``.  A grid point is never reported mis-set
by itself (one moved on a null recording's noise would be a false mis-set; the simulated re-tune of the
branch ``sim-retune2`` gave three on sixteen nulls).

Where no mechanism is named and the reference misfits beyond noise, the same check runs for rule 13
(a simulated re-tune, stop 22): the best parameter's value is estimated between its grid points
(:func:`estimate`), and it is reported mis-set only where its grid point fits within noise and no other
parameter comes close (``verdict.MISSET_DISTINCT_SHARE``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from carsway.diagnose.fit import model_parameters
from carsway.diagnose.predict import Structure, retune_spec
from carsway.diagnose.verdict import map_within_noise

#: The second track realisation: the diagnosis configuration's seed plus this.
SEED_OFFSET = 1
#: Challenger values of each re-tune parameter, in stated uncertainties ``u`` on the scale ``(1 + u)^x``.
STEPS = (-2.0, -1.0, 1.0, 2.0)
#: Parameters that challenge a name: the most influential by the spectral sensitivity ranking.  Eight, where
#: the re-tune fits four (stop 21): the seventh suite run's null-9013 was named "conicity" for a primary
#: longitudinal stiffness 40 % low that the ranking put 7th (verdict rule 12).  Each costs four models.
MAX_CHALLENGE = 8


def with_retune(ref, d: str) -> Structure:
    """``ref``'s structure with file parameter ``d`` re-tuned too."""
    return Structure(mechanisms=ref.structure.mechanisms,
                     retune=tuple(ref.structure.retune) + (() if d in ref.structure.retune else (d,)))


def challengers(params, ref, names) -> list[tuple]:
    """``(parameter, x, structure, theta)``: the reference with one parameter moved by ``x`` uncertainties."""
    out = []
    for d in names:
        spec = retune_spec(params, d)
        if spec is None:
            continue
        u, v0 = params.uncertainty(d), params.get(d)
        st = with_retune(ref, d)
        for x in STEPS:
            th = dict(ref.theta)
            th[f"retune.{d}"] = spec.clip(float(v0 * (1.0 + u) ** x))
            out.append((d, x, st, th))
    return out


def challenge(sim, rec, config, mask, params, ref, named, names) -> dict:
    """Simulate the reference, the named structure and the challengers in one batch on a second track.

    ``sim`` is the stage's :class:`~carsway.diagnose.simbackend.SimulationPredictor` (its layout and speed
    bins are kept, the seed is not).  Returns the BICs (``k`` by :func:`model_parameters`) that rule 11
    reads: ``named``, ``gain`` (reference minus named), ``margin`` (best challenger minus named),
    ``parameter``, ``x`` and ``value`` of the best challenger, ``challenger_within_noise``, ``seed``,
    ``items`` (models simulated) and ``simulated_s`` (vehicle motion simulated); for rule 13 also
    ``runner_up`` (the best challenger of another parameter: ``parameter``, ``x``, ``bic``) and
    ``estimate`` (:func:`estimate` of the best challenger's parameter).
    """
    from carsway.diagnose.refine import _final_rows
    from carsway.diagnose.simbackend import SimulationPredictor

    cfg = replace(config, seed=config.seed + SEED_OFFSET)
    sim2 = SimulationPredictor(params, sim.layout, rec, cfg, bins=sim.bins)
    ch = challengers(params, ref, names)
    items = [(ref.structure, ref.theta), (named.structure, named.theta)] + [(st, th) for _, _, st, th in ch]
    rows = _final_rows(sim2, rec, cfg, mask, items)

    def bic(row, st):
        return row[2] + model_parameters(st, params, rec.channels) * np.log(max(row[3], 2))

    b_ref, b_named = bic(rows[0], ref.structure), bic(rows[1], named.structure)
    out = {"named": named.key, "seed": cfg.seed, "items": len(items), "simulated_s": float(sim2.member_seconds),
           "names": list(names), "reference_bic": float(b_ref), "named_bic": float(b_named),
           "gain": float(b_ref - b_named), "margin": float("nan"), "parameter": None, "x": float("nan"),
           "challenger_bic": float("nan"), "challenger_within_noise": False}
    if ch:
        b_ch = [bic(r, c[2]) for r, c in zip(rows[2:], ch)]
        i = int(np.argmin(b_ch))
        best = rows[2 + i]
        k = model_parameters(ch[i][2], params, rec.channels)
        out.update(margin=float(b_ch[i] - b_named), parameter=ch[i][0], x=float(ch[i][1]),
                   value=float(ch[i][3][f"retune.{ch[i][0]}"]), challenger_bic=float(b_ch[i]),
                   challenger_within_noise=bool(map_within_noise(best[4], best[2], best[3], k)))
        others = [j for j, c in enumerate(ch) if c[0] != ch[i][0]]
        if others:
            j = min(others, key=lambda j: b_ch[j])
            out["runner_up"] = {"parameter": ch[j][0], "x": float(ch[j][1]), "bic": float(b_ch[j])}
        line = [j for j, c in enumerate(ch) if c[0] == ch[i][0]]
        out["estimate"] = estimate(params, ref, ch[i][0], [ch[j][1] for j in line],
                                   [rows[0]] + [rows[2 + j] for j in line], rec, cfg, mask)
    return out


def screen_bins(nuis, mask) -> np.ndarray:
    """The speed bins where the mismatch is: those with a significant cell of the spectral baseline
    ``nuis``, and the first usable bin (all usable bins where none is significant).  The simulation
    stage's scan and design run there (:func:`carsway.diagnose.refine.simulate_and_refine`)."""
    ok = np.flatnonzero(mask.any(axis=(1, 2)))
    hit = np.flatnonzero(nuis.residuals.significant.any(axis=(1, 2)) & mask.any(axis=(1, 2)))
    return np.unique(np.concatenate([hit, ok[:1]])) if hit.size else ok


def retune_check(sim, rec, config, mask, params, ref, names, bins=None) -> dict:
    """Rule 13's second-track check of an unexplained reference: :func:`challenge` of the reference against
    itself, every challenger, in the speed bins ``bins`` (:func:`screen_bins`: where the mismatch is;
    None: every bin).

    In every bin the check cost a 30-minute recording's diagnosis 58 s more (benchmarks/bench_diagnose.py,
    stop 22: 213 s against the 180 s target; seven speed bins, the mismatch in three; a batch costs about
    its bins x length, its members add little).  So it runs where the mismatch is; bins without a
    significant cell fit within noise already and are not judged again - a re-tune that mends the
    mismatch and spoils such a bin would pass (a limit, docs/diagnose.md).  Not shorter: on the seventh
    suite run's stored diagnoses the design's 60 s in every bin found none of the four mis-set
    parameters the finals' 100 s found (parameter-9017 no longer within noise, parameter-9026 another
    parameter best, parameter-9027 and -9031 a rival within 25 %), and a screen at the scan's 42 s lost
    outside-9090's lateral damper (870 lower in BIC at -2 stated uncertainties at 100 s) - near an
    instability short segments scatter (:class:`DiagnoseConfig`).  The reference is simulated in the
    same batch and bins, so the comparison stays like with like.  Returns :func:`challenge`'s keys
    (``named`` the reference, ``gain`` 0), ``segment_s`` and ``bins``; an empty dict without challengers.
    """
    from types import SimpleNamespace

    if not challengers(params, ref, names):
        return {}
    every = np.asarray(sim.bins, int)
    bins = every if bins is None else np.intersect1d(np.asarray(bins, int), every)
    sub = np.zeros_like(mask)
    sub[bins] = mask[bins]
    ch = challenge(SimpleNamespace(layout=sim.layout, bins=bins), rec, config, sub, params, ref, ref, names)
    return {**ch, "segment_s": float(config.sim_segment_s), "bins": [int(b) for b in bins]}


def x_of(params, d: str, value: float) -> float:
    """``value`` of file parameter ``d`` in stated uncertainties from the file's: ``x`` in ``v0 (1 + u)^x``."""
    u, v0 = params.uncertainty(d), params.get(d)
    return float(np.log(value / v0) / np.log1p(u))


def vertex(x, chi2) -> float:
    """The minimum of the parabola through the best point of ``(x, chi2)`` and its two neighbours in ``x``
    (the two on one side at an end), clipped to the grid's ends (``STEPS``); the best point where that
    parabola is not convex or there are fewer than three points.  Local, because chi^2 against a
    parameter is far from a parabola over four stated uncertainties (the seventh suite run's
    parameter-9017: +1187 in BIC at -1 u, -1030 at +1 u)."""
    x, chi2 = np.asarray(x, float), np.asarray(chi2, float)
    order = np.argsort(x)
    x, chi2 = x[order], chi2[order]
    i = int(np.argmin(chi2))
    if len(x) >= 3:
        j = min(max(i - 1, 0), len(x) - 3)
        a, b, _ = np.polyfit(x[j:j + 3], chi2[j:j + 3], 2)
        if a > 0:
            return float(np.clip(-b / (2 * a), min(STEPS), max(STEPS)))
    return float(x[i])


def vertex_spread(x, per_bin, n_boot: int = 200, seed: int = 0) -> tuple[float, float]:
    """:func:`vertex` of the chi^2 summed over speed bins (``per_bin``: points x bins), and its standard
    deviation over ``n_boot`` resamples of the bins with replacement (NaN with fewer than three bins)."""
    per_bin = np.asarray(per_bin, float)
    xv = vertex(x, per_bin.sum(axis=1))
    nb = per_bin.shape[1]
    if nb < 3:
        return xv, float("nan")
    rng = np.random.default_rng(seed)
    boot = [vertex(x, per_bin[:, rng.integers(0, nb, nb)].sum(axis=1)) for _ in range(n_boot)]
    return xv, float(np.std(boot))


def estimate(params, ref, d: str, xs, rows, rec, config, mask, n_boot: int = 200, seed: int = 0) -> dict:
    """Rule 13's value of ``d``: the vertex of a parabola in ``x`` through the reference and ``d``'s grid.

    ``rows``: the reference's row, then those of ``d`` at ``xs`` (stated uncertainties, ``challengers``).
    The reference sits at ``d``'s value in it (the file's, or the spectral re-tune's).  :func:`vertex`
    gives the estimate.  ``sd_x`` is the spread of the vertex over
    bootstrap resamples of the speed bins (as :func:`carsway.diagnose.refine._bootstrap_sd`): the
    curvature alone ignores that a second track would move it.  Returns ``x``, ``value``, ``sd_x``, ``sd``
    (of the value, on the log scale's first order) and ``at_end`` (the vertex at a grid end).
    """
    from carsway.diagnose.refine import _chi2

    x_ref = x_of(params, d, ref.theta.get(f"retune.{d}", params.get(d)))
    ok = np.flatnonzero(mask.any(axis=(1, 2)))
    per_bin = np.array([[_chi2(rec, r[5], r[6], r[1], config, mask, [b], profile=False)[0] for b in ok]
                        for r in rows])
    xv, sd_x = vertex_spread([x_ref] + [float(v) for v in xs], per_bin, n_boot, seed)
    lo, hi = min(STEPS), max(STEPS)
    spec = retune_spec(params, d)
    u, v0 = params.uncertainty(d), params.get(d)
    value = float(spec.clip(v0 * (1.0 + u) ** xv))
    return {"parameter": d, "x": xv, "value": value, "sd_x": sd_x, "sd": value * np.log1p(u) * sd_x,
            "at_end": bool(min(abs(xv - lo), abs(xv - hi)) < 1e-9)}
