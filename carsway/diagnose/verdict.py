"""Three honest outcomes: nothing is missing, a named mechanism (or two), or an unexplained residual.

Rules (issue 5 §3; notes §10 "two questions come first"):

1. **Nothing is missing** if the baseline with the track level and slope
   fitted explains the recording within noise (no significant cell, the map's
   chi^2 test does not reject at 1 %), or if re-tuning the file's own
   parameters within their uncertainty does; a parameter the re-tune had to
   move by more than its stated uncertainty is reported as mis-set (only
   then: with the file's values within noise nothing is mis-set), with low
   confidence (rule 14).
2. **A named mechanism** only if all hold for the best candidate (lowest BIC):
   it improves on the re-tuned baseline by ``DELTA_BIC_NAME`` or more, its
   held-out chi^2 per cell is lower than the re-tuned baseline's (where both
   have one: the simulated re-tuned baseline has none, so a decision made by
   simulation applies this test to singles only where the baseline is the
   reference - and the simulated baseline carries the spectral baseline's
   score, so the test then compares two models' scores; it blocked no name in
   the stored suite runs 6-10, docs/diagnose.md Limits), it
   *explains* the residual (fits within noise, or removes at least
   ``EXPLAINED_FRACTION`` of the excess chi^2 and leaves (almost) no finding), and
   it is *distinct*: the runner-up's BIC is at least ``DELTA_BIC_DISTINCT``
   higher.  Otherwise two candidates within ``DELTA_BIC_DISTINCT`` are
   reported together as indistinguishable ("either ... or ...") with low
   confidence.  A pair is named when it explains and the best single does not.
3. Otherwise **unexplained residual at ... Hz, ... km/h** with the description
   of the largest remaining finding - never a confident wrong name.
4. A "mechanism" that only moves parameters the vehicle file already has, each
   within ``RETUNE_UNCERTAINTIES`` of its stated uncertainty (on the log scale
   the re-tune uses, :func:`carsway.diagnose.retune.mis_set`), is a mis-set
   parameter, not missing physics: the outcome is "nothing is missing, but
   ... is mis-set" (issue 5 §3: "a mis-set parameter is reported as such").
   Only the parameters moved by more than one stated uncertainty are called
   mis-set (the criterion of :func:`carsway.diagnose.retune.mis_set` and rule
   13); where none is, the file fits within its stated uncertainties and the
   headline says so, with nothing mis-set (stop 23: the seventh twin run's
   null-9008, and null-9013 re-run then, were called mis-set for moves of
   0.4 uncertainties).  Confidence: low with a mis-set parameter (rule 14),
   else the name's, at most moderate.
5. A named mechanism whose fit needs a parameter within ``EDGE_FRACTION`` of
   the end of its plausible range (the catalogue's bounds) is being stretched
   to imitate something else as often as it is the answer: it keeps its name
   but only **low** confidence, and the reason says which value sits where.
6. A pair is named (with **moderate** confidence) only if it and the best single
   have a held-out score (the spectral model's pairs are fitted jointly and
   cross-validated); the simulation's pair is the two best singles' values
   combined, without a fit of its own or a held-out score, and is not named:
   the rules for a single go on (twin suite: a null recording got "bump stop
   and yaw-damper unloading", moderate, from it; at low confidence, in the
   third run's 104 cases, such pairs were named 5 times, on 2 nulls and 1
   parameter-only case among them, and never fully right).
7. **In part**: the best single candidate that would be named but does not
   explain - it removes at least ``PARTIAL_FRACTION`` of the excess chi^2 and
   leaves at most ``PARTIAL_FINDINGS`` of the findings, but more than rule 2
   allows - is named as "missing physics, in part: ..." with **low**
   confidence and the largest remaining finding.  (Twin suite, 2026-12-13:
   the true damper series stiffness removed 73-75 % of the excess where no
   wrong candidate removed more than 47 %; the thresholds sit between.)
8. **Its own signature**: a named mechanism keeps high or moderate confidence
   only if the residual shows the signature its catalogue module describes
   (:meth:`Mechanism.plausibility` of the collapse tests' summary at least
   ``SIGNATURE_MIN``); otherwise low, and the reason says so.  (Twin suite,
   2026-12-13: a broken anti-roll bar - outside the catalogue - was fitted
   within noise by a conicity, confidence high, while its residual sat in
   the carbody channels alone: conicity plausibility 0.25; the correctly
   named mechanisms had 0.5-1.0.)
9. **Mis-set beside a name**: with a named mechanism, the mis-set parameters
   reported are those of the named structure's own fit, not the re-tuned
   baseline's (those explain the misfit without the mechanism).
10. **Both models need it**: a mechanism named by the simulation keeps high or
    moderate confidence only if the spectral model, too, needs a mechanism:
    there the re-tuned baseline did not fit within noise and the best single
    candidate improved on it (:func:`spectral_gain` above ``SPECTRAL_GAIN_MIN``,
    0; from stop 16 to 18 it had to improve by ``DELTA_BIC_NAME``).  In the
    simulation the candidates are fitted (scan, design, valley line) but the
    re-tune is only simulated at the
    spectral model's values, so a candidate can gain what a re-tune fitted
    there would have gained; the spectral model fits both alike.  Otherwise
    the name stays, with **low** confidence.  (Set looking at the fourth
    suite run, seeds 6000-6103: parameter-6030, the carbody yaw inertia 15 %
    high, was named "conicity" with high confidence - conicity 0.0286 where
    the file says 0.021 - while the spectral model found conicity 41 worse
    in BIC than its re-tuned baseline.  In the third run's 104 cases every
    high or moderate name, each a mechanism the truth had, had a spectral
    gain of 22 or more.)  The strength of the evidence, 10 in BIC, is now
    rule 11's to demand, in the simulation itself: on the fourth run rule 11
    alone demoted everything rule 10 had (parameter-6030 at -425 against its
    best challenger; the right name mechanism-6050, spectral gain 2.8, at -31),
    and the README's unloading twin, named high by rule 11 (margins 157 and
    251 on the machine it was first run on, 240 and 235 on a 2-core AMD EPYC),
    has a spectral gain above 10 on the first and 8.7 on the second (stop 19):
    a threshold that differences from the last digits on decide is no guard.
11. **Against a simulated re-tune, on a second track**: a name made by simulation keeps high or moderate
    confidence only if, simulated once more in one batch on another track realisation
    (:mod:`carsway.diagnose.challenge`), it improves by ``DELTA_BIC_NAME`` or more on the reference and
    on every challenger - the reference with one re-tune parameter moved up to two stated
    uncertainties.  Otherwise the name stays, with **low** confidence, and the reason gives the
    challenger.  Rule 10 compares with the spectral model's re-tune; this rule fits a re-tune in the
    simulation itself (coarsely: a grid), and so also catches a re-tune the spectral model missed
    (fourth suite run: parameter-6025, yaw inertia 17 % high, "conicity" high; the spectral re-tune had
    left the yaw inertia at the file's value).

12. **A re-tune that fits better withdraws the name** (stop 21): rule 11's check runs for every name made
    by simulation, low confidence too, with the challengers drawn from the eight most influential file
    parameters (``challenge.MAX_CHALLENGE``, the re-tune fits four).  Where a challenger - the reference
    with one file parameter moved by at most two stated uncertainties - is ``DELTA_BIC_NAME`` or more lower
    in BIC than the name, the name is withdrawn: "nothing is missing" if that challenger fits within noise
    (moderate; low where it sits at two stated uncertainties, the end of the re-tune's range, as rule 5),
    else "unexplained", the challenger given in both.  No parameter is reported mis-set from
    it (a grid point, see :mod:`carsway.diagnose.challenge`).  Set looking at the seventh suite run (seeds
    9000-9103): null-9013, whose truth had the primary longitudinal stiffness 40 % low (0.8 of its stated
    50 %; the spectral sensitivity ranked it 7th, so the re-tune left it out), was named "conicity" at low
    confidence; on the second track the stiffness at -1 stated uncertainty had chi^2 160.8 on 336 cells,
    the named conicity 423.0, the baseline 555.7 (BIC 285 below the name).  Near the stability limit the
    time simulation is far more sensitive to such a parameter than the equivalent-linear ranking says
    (here 10-12 dB at 185 km/h in the swaying band for the stiffness alone).

13. **A simulated re-tune names a mis-set parameter** (stop 22): where no mechanism is named and the
    reference misfits beyond noise ("unexplained", or a name rule 12 withdrew), the second-track check
    runs too (for an unexplained reference in the speed bins where the mismatch is,
    :func:`carsway.diagnose.challenge.retune_check`).  If its best challenger improves on the reference by ``DELTA_BIC_NAME`` or more and no
    other parameter comes close - the best challenger of another parameter gains less by at least
    ``max(DELTA_BIC_NAME, MISSET_DISTINCT_SHARE * gain)`` - that parameter is the one the recording
    points at: its value is estimated between the grid points (:func:`carsway.diagnose.challenge.estimate`,
    a parabola through the reference and its grid, the spread over bootstrapped speed bins) and, where the
    grid point fits within noise, the outcome is "nothing is missing, but X is mis-set" if the estimate is
    more than one stated uncertainty and two of its standard deviations from the file's value
    (:func:`carsway.diagnose.retune.mis_set`), else "nothing is missing: re-tuning X ... fits"; moderate,
    low with the estimate at the end of the grid.  Where another parameter comes close and the grid point
    fits within noise: "nothing is missing", low, both given, nothing mis-set (the recording cannot say
    which).  Where it does not fit within noise the outcome stays "unexplained" and the headline adds
    the parameter that reduces it most.  The share is relative because the track realisation's scatter
    grows with the change (set on the seventh suite run, seeds 9000-9103, stored diagnoses through
    ``benchmarks/challenge_stored.py``: the four "unexplained" parameter-only cases had the true parameter
    best, the best other parameter 42-53 % behind it; the one "unexplained" null, null-9015 - five
    parameters jittered by up to 0.6 stated uncertainties - had four parameters within 5 % of each other).
    The suite's earlier runs never named a mis-set parameter (0/16 in the sixth and seventh): the spectral
    re-tune, which rule 1 reads, fits four parameters of an equivalent-linear model.

14. **A mis-set call needs its own check** (stop 24): "nothing is missing, but X is mis-set" from rule 1
    (the re-tuned baseline fits within noise with X moved beyond its stated uncertainty) or rule 4 (the
    best candidate only re-sets file parameters) has **low** confidence: no test there tells a mis-set X
    from a mechanism with the same effect, and a name would have had to pass rules 8, 10 and 11 first.
    Only rule 13's mis-set, simulated on a second track against the other parameters, keeps moderate.
    Rule 4 never raises a confidence either (until stop 24 it set moderate, also on a rule-7 low).
    And a re-tune that fits within noise only by moving a parameter beyond its stated uncertainty does not
    end the diagnosis where the best candidate is ``DELTA_BIC_NAME`` or more lower in BIC and explains:
    the candidate rules (2 and after) judge the candidates against it, and a name they make replaces the
    mis-set call (issue 5 §3: re-tune *within* the stated uncertainty first).  The tenth run's
    mechanism-11034 had the conicity candidate 169 lower in BIC than that re-tune, both within noise;
    re-decided it is named conicity, low (rule 10), at 0.04934 for a truth of 0.04931.
    Set looking at the stored diagnoses of suite runs six to ten: the mis-set calls of rules 1 and 4
    were 0 right of 7 (mechanism-8048, 9056, 9064, 9068, null-9008, outside-9094 at moderate,
    mechanism-11034 at high - a conicity of 0.049, the file's 0.021, taken for the contact reference
    amplitude and creep reduction); rule 13's were right on 4 of 5 parameter-only cases, and it called 3 broken anti-roll
    bars a secondary vertical stiffness (a roll stiffness, but not the bar, which no re-tune holds).
15. **Beside an unexplained residual nothing is called mis-set** (stop 24): the re-tune's moves there did
    not remove the misfit, so they compensate for what is missing (rule 1 calls a move mis-set only where
    the re-tune fits). They are kept as ``moved`` and given in the reasons.  In the same stored runs 19
    unexplained verdicts listed mis-set parameters; one was right (outside-8098, the stiff air springs).

BIC differences follow Kass & Raftery (1995, JASA 90:773): above 10 "very
strong", 6-10 "strong".
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from carsway.diagnose.collapse import describe
from carsway.diagnose.retune import mis_set as moved_parameters
from carsway.errors import ParameterError

DELTA_BIC_NAME = 10.0
#: Rule 10: the spectral model's best single candidate must improve on its re-tuned baseline by more.
SPECTRAL_GAIN_MIN = 0.0
DELTA_BIC_DISTINCT = 6.0
EXPLAINED_FRACTION = 0.8
#: Rule 8: least plausibility (Mechanism.plausibility of the collapse signature) for high or moderate confidence.
SIGNATURE_MIN = 0.4
#: Rule 7 (a partial explanation, low confidence): share of the excess chi^2 removed, and the findings
#: left as a share of the reference's.
PARTIAL_FRACTION = 0.6
PARTIAL_FINDINGS = 0.5
ALPHA = 0.01
#: Share of a parameter's range (log range for positive parameters) that counts as "at its edge".
EDGE_FRACTION = 0.1
#: A file parameter moved by at most this many stated uncertainties is a re-tune, not new physics (the
#: re-tune itself is bounded to value (1 +- 2u)).
RETUNE_UNCERTAINTIES = 2.0
#: Rule 13: the best challenger of another parameter must gain at least this share of the best's gain less.
MISSET_DISTINCT_SHARE = 0.25


@dataclass(frozen=True)
class Verdict:
    outcome: str                 # nothing_missing | mechanism | unexplained | not_diagnosed
    headline: str
    confidence: str              # high | moderate | low | n/a
    named: tuple = ()            # mechanism keys
    alternatives: tuple = ()     # indistinguishable alternatives
    best: object = None          # FitResult of the chosen structure
    reasons: tuple = ()
    mis_set: tuple = ()
    extra: dict = field(default_factory=dict)
    moved: tuple = ()            # re-tune moves beyond the stated uncertainty not called mis-set (rule 15)

    def to_dict(self) -> dict:
        return {"outcome": self.outcome, "headline": self.headline, "confidence": self.confidence,
                "named": list(self.named), "alternatives": list(self.alternatives), "reasons": list(self.reasons),
                "mis_set": list(self.mis_set), "moved": list(self.moved),
                "structure": None if self.best is None else self.best.key}


def within_noise(fr, alpha: float = ALPHA) -> bool:
    """The fit's residual on its cells passes the noise test (no finding, chi^2 not rejected)."""
    return map_within_noise(fr.residuals, fr.chi2, fr.n_cells, fr.n_params, alpha)


def map_within_noise(rm, chi2: float, n_cells: int, n_params: int, alpha: float = ALPHA) -> bool:
    """:func:`within_noise` of a residual map ``rm`` with its chi^2 over ``n_cells`` and ``n_params`` fitted."""
    from scipy import stats

    sig = rm.significant & rm.valid
    dof = max(1, n_cells - n_params)
    return (not sig.any()) and stats.chi2.sf(chi2, dof) > alpha


def excess(fr) -> float:
    return max(0.0, fr.chi2 - (fr.n_cells - fr.n_params))


def findings(*frs) -> int:
    """The most finding cells among ``frs`` (None skipped): the size of the mismatch found."""
    return max([int(f.residuals.significant.sum()) for f in frs if f is not None] or [0])


def explains(fr, reference, baseline=None) -> bool:
    """Within noise, or the excess chi^2 cut by ``EXPLAINED_FRACTION`` with (almost) no finding left.

    "Almost": at most one finding cell in ten of the mismatch found (the reference's or the baseline's,
    whichever has more; at least one) may remain, so that a lone cell elsewhere in the map does not block
    a structure that removed the mismatch.  (The baseline's too since 2026-12-13: a re-tune that fits
    better cuts the reference's findings and with them the allowance - with the simulated re-tune of
    the branch ``sim-retune`` the suite's mechanism-5033, the true series stiffness, left 5 cells where
    the re-tuned baseline had 46, and went from named to "in part".  On main's third-run diagnoses the
    change alters no verdict.)
    """
    if within_noise(fr):
        return True
    left = findings(fr)
    allowed = max(1, int(0.1 * findings(reference, baseline)))
    return removed_share(fr, reference) >= EXPLAINED_FRACTION and left <= allowed


def removed_share(fr, reference) -> float:
    """Share of the reference's excess chi^2 that ``fr`` removes (0 when the reference has none)."""
    ex = excess(reference)
    return float(max(0.0, 1.0 - excess(fr) / ex)) if ex > 0 else 0.0


def at_edge(fr) -> list[str]:
    """Fitted mechanism parameters within ``EDGE_FRACTION`` of a bound of their plausible range."""
    out = []
    theta = getattr(fr, "theta", None) or {}
    for m in fr.structure.mechanisms:
        for spec in getattr(m, "parameters", ()):
            v = theta.get(f"{m.key}.{spec.name}")
            if v is None or not np.isfinite(v):
                continue
            lo, hi = spec.bounds_internal()
            u = spec.to_internal(spec.clip(float(v)))
            if hi > lo and min(u - lo, hi - u) <= EDGE_FRACTION * (hi - lo):
                out.append(f"{m.key} {spec.name} = {v:.3g} {spec.unit} at the edge of its plausible range "
                           f"{spec.lo:g}-{spec.hi:g}")
    return out


def file_changes(params, fr) -> list[dict] | None:
    """The vehicle-file parameters a fitted structure changes, with the change in stated uncertainties.

    ``None`` if a mechanism of the structure is not a change of file parameters (a sensor-side or
    track mechanism, or a parameter without a stated uncertainty): that is new physics by construction.
    """
    from carsway.diagnose.predict import mechanism_theta
    from carsway.diagnose.retune import n_uncertainties

    theta = getattr(fr, "theta", None) or {}
    out = []
    for m in fr.structure.mechanisms:
        try:
            new = m.vehicle(params, mechanism_theta(theta, m))
        except ParameterError:  # values the vehicle file refuses
            return None
        if new is None:
            return None
        for dotted in new.meta:
            v0, v = params.get(dotted), new.get(dotted)
            if not isinstance(v0, (int, float)) or isinstance(v0, bool) or v0 == v:
                continue
            u = params.uncertainty(dotted)
            if u is None or u <= 0 or v0 == 0 or v / v0 <= 0:
                return None
            out.append({"parameter": dotted, "file_value": float(v0), "fitted_value": float(v),
                        "change": float(v / v0 - 1.0), "stated_uncertainty": float(u),
                        "n_uncertainties": n_uncertainties(v0, v, u)})
    return out


def _retune_checked(v: "Verdict", params) -> "Verdict":
    """Rule 4: a mechanism that only moves file parameters within their uncertainty is a mis-set parameter."""
    if params is None or v.outcome != "mechanism" or v.best is None:
        return v
    ch = file_changes(params, v.best)
    if not ch or any(c["n_uncertainties"] > RETUNE_UNCERTAINTIES for c in ch):
        return v
    moved = [c for c in ch if c["n_uncertainties"] > 1.0]
    why = "; ".join(f"{c['parameter']} {c['file_value']:.4g} -> {c['fitted_value']:.4g} "
                    f"({c['n_uncertainties']:.1f} stated uncertainties)" for c in ch)
    if moved:
        head = _unchecked_mis_set_head([c["parameter"] for c in moved])
    else:
        head = (f"nothing is missing: {v.best.key} fits by moving {', '.join(c['parameter'] for c in ch)} within "
                f"the file's stated uncertainty ({why})")
    conf = "low" if moved else at_most(v.confidence, "moderate")
    return replace(v, outcome="nothing_missing", headline=head, confidence=conf, named=(), alternatives=(),
                   mis_set=tuple(v.mis_set) + tuple(moved),
                   reasons=v.reasons + (f"{v.best.key} only re-sets file parameters within "
                                        f"{RETUNE_UNCERTAINTIES:g} stated uncertainties: {why}",)
                   + ((UNCHECKED_MIS_SET,) if moved else ()))


#: Confidences from the weakest; a rule may lower a verdict's confidence, never raise it.
CONFIDENCES = ("low", "moderate", "high")
#: Rule 14's words in the headline.
UNCHECKED_HEAD = " (not checked against a mechanism with the same effect)"
#: Rule 14's reason.
UNCHECKED_MIS_SET = ("a mis-set parameter called from a fit alone (rule 1 or 4) is not checked against a mechanism "
                     "with the same effect: low confidence")


def _unchecked_mis_set_head(names) -> str:
    """Rule 14's headline of parameters called mis-set from a fit alone (rules 1 and 4)."""
    return (f"nothing is missing, but {', '.join(names)} {'is' if len(names) == 1 else 'are'} mis-set in the "
            f"vehicle file{UNCHECKED_HEAD}")


def at_most(confidence: str, cap: str) -> str:
    """``confidence``, lowered to ``cap`` where it is higher (``n/a`` stays)."""
    if confidence not in CONFIDENCES:
        return confidence
    return CONFIDENCES[min(CONFIDENCES.index(confidence), CONFIDENCES.index(cap))]


def _unexplained_moves(v: "Verdict") -> "Verdict":
    """Rule 15: beside an unexplained residual the re-tune's moves are compensation, not mis-set parameters."""
    if v.outcome != "unexplained" or not v.mis_set:
        return v
    why = "; ".join(f"{m['parameter']} {m['file_value']:.4g} -> {m['fitted_value']:.4g}" for m in v.mis_set)
    return replace(v, mis_set=(), moved=tuple(v.mis_set),
                   reasons=v.reasons + (f"the re-tune moved {why} by more than the stated uncertainty without removing "
                                        "the residual: not called mis-set",))


def _edge_checked(v: "Verdict") -> "Verdict":
    """Rule 5: a mechanism fitted at the edge of its range is named with low confidence only."""
    if v.outcome != "mechanism" or v.best is None:
        return v
    edges = at_edge(v.best)
    if not edges:
        return v
    return replace(v, confidence="low", headline=v.headline + " (a fitted value is at the edge of its range)",
                   reasons=v.reasons + tuple(edges))


def unexplained_headline(fr) -> str:
    col = describe(fr.residuals)
    if col.findings:
        f = col.findings[0]
        where = "above" if f.sign > 0 else "below"
        return (f"unexplained residual at {f.freq_hz:.2g} Hz, {f.speed_lo_kmh:.0f}-{f.speed_hi_kmh:.0f} km/h "
                f"({f.channel} {abs(f.mean_db):.0f} dB {where} the best model)")
    return "unexplained residual: the best candidate does not reach the noise level"


def _signature_checked(v: "Verdict", signature) -> "Verdict":
    """Rule 8: a mechanism whose signature the residual does not show is named with low confidence only."""
    if signature is None or v.outcome != "mechanism" or v.best is None or v.confidence == "low":
        return v
    weak = [(m.key, m.plausibility(signature)) for m in v.best.structure.mechanisms]
    weak = [(k, p) for k, p in weak if p < SIGNATURE_MIN]
    if not weak:
        return v
    why = "; ".join(f"{k}: the residual does not show its signature (plausibility {p:.2f} from the collapse "
                    f"tests, below {SIGNATURE_MIN:g})" for k, p in weak)
    return replace(v, confidence="low", headline=v.headline + " (the residual lacks its signature)",
                   reasons=v.reasons + (why,))


def reference(baseline, retuned):
    """What rule 2 compares candidates with: the re-tuned baseline, or the baseline where re-tuning did not
    improve the BIC."""
    return retuned if retuned is not None and retuned.bic <= baseline.bic else baseline


def spectral_gain(baseline, retuned, candidates) -> float:
    """Rule 10's evidence: the BIC by which the best single candidate improves on :func:`reference`.

    0 when the baseline or the re-tuned baseline fits within noise (no mechanism is needed), NaN when no
    candidate was fitted.
    """
    if within_noise(baseline) or (retuned is not None and within_noise(retuned)):
        return 0.0
    bics = [c.bic for c in candidates if np.isfinite(c.bic)]
    return float(reference(baseline, retuned).bic - min(bics)) if bics else float("nan")


def _models_checked(v: "Verdict", gain) -> "Verdict":
    """Rule 10: a name only the simulation needs gets low confidence."""
    if gain is None or not np.isfinite(gain) or gain > SPECTRAL_GAIN_MIN:
        return v
    if v.outcome != "mechanism" or v.confidence not in ("high", "moderate"):
        return v
    why = (f"the spectral model, which fits the re-tune and the candidates alike, does not need a mechanism "
           f"(its best single candidate gains {gain:.1f} in BIC on its re-tuned baseline, not above "
           f"{SPECTRAL_GAIN_MIN:g}): in the simulation the candidates are fitted but the re-tune is not")
    return replace(v, confidence="low", headline=v.headline + " (only the simulation needs it)",
                   reasons=v.reasons + (why,))


def decide(baseline, retuned, candidates, pairs=(), mis_set=(), titles=None, params=None,
           signature=None, spectral_gain=None, challenge=None) -> Verdict:
    """Apply the rules of the module docstring to fitted structures (FitResult objects).

    ``params`` (the baseline vehicle) enables rule 4; without it a re-set file parameter can be named.
    ``signature`` (the collapse tests' summary of the baseline's residual,
    :attr:`carsway.diagnose.collapse.CollapseResult.signature`) enables rule 8.  ``spectral_gain``
    (:func:`spectral_gain` of the spectral stage, for a decision made by simulation) enables rule 10,
    ``challenge`` (:func:`carsway.diagnose.challenge.challenge` of the name) rule 11.
    """
    v = _decide(baseline, retuned, candidates, pairs, mis_set, titles)
    v = _signature_checked(_edge_checked(_retune_checked(_own_mis_set(v, params), params)), signature)
    v = _models_checked(v, spectral_gain)
    ref = reference(baseline, retuned)
    v = _simulated_retune(_challenge_checked(_withdrawn(v, challenge, ref), challenge), challenge, ref, params)
    return _unexplained_moves(v)


def challenge_wanted(v: "Verdict") -> bool:
    """Rules 11 and 12 apply: a named mechanism, at any confidence (the simulation stage then runs the check)."""
    return v.outcome == "mechanism" and v.best is not None


def retune_wanted(v: "Verdict") -> bool:
    """Rule 13 applies: no name and a misfit beyond noise (the simulation stage then runs the check)."""
    return v.outcome == "unexplained" and v.best is not None


#: How rule 13's reason starts (:func:`simulated_retune` finds it).
RETUNED = "re-tuned by simulation: "


def simulated_retune(reasons) -> bool:
    """Rule 13 turned the verdict with these ``reasons`` into "nothing is missing" with a simulated re-tune."""
    return any(r.startswith(RETUNED) for r in reasons)


def _simulated_retune(v: "Verdict", ch, ref, params) -> "Verdict":
    """Rule 13: the second-track check's best re-tune, where it alone points at one parameter."""
    if (not ch or params is None or ref is None or v.outcome == "mechanism" or not ch.get("parameter")
            or not ch.get("estimate") or (v.outcome == "nothing_missing" and not withdrawn(v.reasons))):
        return v
    gain = ch["reference_bic"] - ch["challenger_bic"]
    if not gain >= DELTA_BIC_NAME:
        return v
    run = ch.get("runner_up")
    gain2 = ch["reference_bic"] - run["bic"] if run else float("-inf")
    need = max(DELTA_BIC_NAME, MISSET_DISTINCT_SHARE * gain)
    distinct = gain - gain2 >= need
    d, est = ch["parameter"], ch["estimate"]
    grid = f"{d} by {ch['x']:+g} stated uncertainties"
    rival = (f"; {run['parameter']} by {run['x']:+g} gains {gain2:.1f}" if run else "")
    why = (f"{RETUNED}on a second track realisation the reference with {grid} is {gain:.1f} lower in BIC"
           f"{rival} (distinct needs {need:.1f} less)")
    if not ch.get("challenger_within_noise"):
        if not distinct or v.outcome != "unexplained" or withdrawn(v.reasons):
            return v   # (rule 12's headline gives the challenger already)
        return replace(v, headline=v.headline + f"; re-tuning {grid} reduces it most (BIC {gain:.1f} lower)",
                       reasons=v.reasons + (why.replace(RETUNED, "simulated re-tune: ", 1)
                                            + "; it does not fit within noise",))
    if not distinct:
        head = (f"nothing is missing: re-tuning {grid} fits the recording within noise, and "
                f"{run['parameter']} does nearly as well (the recording cannot tell which is off)")
        return Verdict("nothing_missing", head, "low", best=ref,
                       reasons=v.reasons + (why + "; not distinct: nothing reported mis-set",))
    where = f"estimate {est['x']:+.2f} +- {est['sd_x']:.2f} stated uncertainties"
    moved = moved_parameters(params, {f"retune.{d}": est["value"]}, {f"retune.{d}": est["sd"]})
    conf = "low" if est.get("at_end") else "moderate"
    end = " (at the end of the re-tune's range)" if est.get("at_end") else ""
    if moved:
        head = (f"nothing is missing, but {d} is mis-set in the vehicle file: {est['value']:.4g} where the "
                f"file says {params.get(d):.4g} ({where}){end}")
    else:
        if abs(est["x"]) <= 1.0:
            why_not = "within its stated uncertainty"
        elif est.get("sd") is None or not np.isfinite(est["sd"]):
            why_not = "too few speed bins for its spread, so not reported mis-set"
        else:
            why_not = "not two standard deviations from the file's value, so not reported mis-set"
        head = f"nothing is missing: re-tuning {d} ({where}; {why_not}) fits the recording within noise{end}"
    return Verdict("nothing_missing", head, conf, best=ref, mis_set=tuple(moved),
                   reasons=v.reasons + (why + f"; the grid point fits within noise; {where}",))


def retune_fits(v: "Verdict", ch) -> bool:
    """Rule 12 or 13 ended on "nothing is missing" for a simulated re-tune that fits within noise: the model
    after is the reference with the check's ``parameter`` at its grid ``value`` (the improved vehicle file
    and, in the simulation stage, the final model carry it)."""
    return (bool(ch) and v.outcome == "nothing_missing" and bool(ch.get("challenger_within_noise"))
            and (withdrawn(v.reasons) or simulated_retune(v.reasons)))


#: How rule 12's reason starts: :func:`withdrawn` finds it in a verdict's reasons.
WITHDRAWN = "withdrawn: "


def withdrawn(reasons) -> bool:
    """Rule 12 withdrew the name of the verdict with these ``reasons`` (a Verdict's, or its ``to_dict``'s)."""
    return any(r.startswith(WITHDRAWN) for r in reasons)


def _withdrawn(v: "Verdict", ch, ref) -> "Verdict":
    """Rule 12: a name that a simulated re-tune of the file's own parameters beats on a second track is withdrawn."""
    if not ch or not challenge_wanted(v) or ch.get("named") != v.best.key:
        return v
    margin = ch.get("margin", float("nan"))
    if not (np.isfinite(margin) and margin <= -DELTA_BIC_NAME):
        return v
    moved = f"{ch['parameter']} by {ch['x']:+g} stated uncertainties"
    why = (f"{WITHDRAWN}{v.best.key} was named, but on a second track realisation re-tuning {moved} fits better "
           f"(BIC {-margin:.1f} below the name's): a file parameter within its uncertainty does what the "
           "mechanism did (the challenger is a grid point, so no parameter is reported mis-set)")
    if ch.get("challenger_within_noise"):
        head = (f"nothing is missing: re-tuning {moved}, within the file's uncertainty, fits the recording "
                "better than any mechanism")
        # at the end of the re-tune's range the move may stand in for what lies beyond it (as rule 5)
        edge = abs(ch["x"]) >= RETUNE_UNCERTAINTIES
        if edge:
            head += " (at the end of the re-tune's range)"
            why += (f"; {ch['parameter']} at {RETUNE_UNCERTAINTIES:g} stated uncertainties is the end of the "
                    "re-tune's range, so it may stand in for a mechanism")
        return Verdict("nothing_missing", head, "low" if edge else "moderate", best=ref, reasons=v.reasons + (why,))
    head = unexplained_headline(ref) + f"; re-tuning {moved} fits better than any mechanism"
    return Verdict("unexplained", head, "n/a", best=ref, reasons=v.reasons + (why,))


def _challenge_checked(v: "Verdict", ch) -> "Verdict":
    """Rule 11: a name that does not hold against a simulated re-tune on a second track gets low confidence."""
    if not ch or not challenge_wanted(v) or ch.get("named") != v.best.key or v.confidence == "low":
        return v
    why = []
    matched = np.isfinite(ch["margin"]) and ch["margin"] < DELTA_BIC_NAME   # a challenger fits as well
    if not ch["gain"] >= DELTA_BIC_NAME:
        why.append(f"on a second track realisation it improves on the reference by {ch['gain']:.1f} in BIC, "
                   f"under {DELTA_BIC_NAME:g}")
    if matched:
        why.append(f"re-tuning {ch['parameter']} by {ch['x']:+g} stated uncertainties fits "
                   f"{'better' if ch['margin'] < 0 else 'about as well'} there (BIC {abs(ch['margin']):.1f} "
                   f"{'below' if ch['margin'] < 0 else 'above'} the name's, under {DELTA_BIC_NAME:g} above)")
    if not why:
        return v
    tag = " (a simulated re-tune fits about as well)" if matched else " (not confirmed on a second track realisation)"
    return replace(v, confidence="low", headline=v.headline + tag, reasons=v.reasons + ("; ".join(why),))


def _own_mis_set(v: "Verdict", params) -> "Verdict":
    """Rule 9: with a named mechanism the mis-set parameters are those of the named structure's own fit.

    The re-tuned baseline's mis-set parameters explain the misfit without the mechanism; reported beside
    it they contradict it: the third suite run's mechanism-5033 (the true series stiffness, named) listed
    carbody.yaw_inertia_kgm2 as mis-set by the spectral re-tune, and on the branch ``sim-retune``
    mechanism-5077 (a flexible mode) got creep.reduction from the simulated re-tune that the mode beat.
    """
    if params is None or v.outcome != "mechanism" or v.best is None:
        return v
    return replace(v, mis_set=tuple(moved_parameters(params, v.best.theta, v.best.sd)))


def _decide(baseline, retuned, candidates, pairs=(), mis_set=(), titles=None) -> Verdict:
    titles = titles or {}
    reasons = []
    if within_noise(baseline):
        # no mis-set parameter beside it: the file's values fit, and a re-tune's moves are then the prior's
        # compromise among correlated parameters (on the sim-retune branch the suite's parameter-5030,
        # the yaw inertia 12 % low, had its simulated re-tune call contact.reference_amplitude_m "mis-set")
        return Verdict("nothing_missing", "nothing is missing: the baseline fits the recording within noise",
                       "high", best=baseline, reasons=("baseline within noise",))
    ref = reference(baseline, retuned)
    if retuned is not None and ref is baseline:
        # the re-tune did not help (in this model): judge candidates against the baseline
        reasons.append("the re-tuned baseline is not better than the baseline; candidates are judged against "
                       "the baseline")
    if retuned is not None and within_noise(retuned):
        ms = tuple(mis_set)
        why = ("re-tuned baseline within noise",)
        if ms:
            names = ", ".join(m["parameter"] for m in ms)
            head = _unchecked_mis_set_head([m["parameter"] for m in ms])
            why += (UNCHECKED_MIS_SET,)
        else:
            head = "nothing is missing: re-tuning the file's parameters within their uncertainty fits the recording"
        r1 = Verdict("nothing_missing", head, "low" if ms else "high", best=retuned, reasons=why, mis_set=ms)
        fitted = [c for c in candidates if np.isfinite(c.bic)]
        rival = min(fitted, key=lambda c: c.bic) if (ms and fitted) else None
        if rival is None or not (retuned.bic - rival.bic >= DELTA_BIC_NAME and explains(rival, retuned, baseline)):
            return r1
        # rule 14: a re-tune that fits only beyond the stated uncertainty does not end the diagnosis where a
        # candidate does far better; the candidate rules decide, and only a name replaces the mis-set call
        v = _judge(baseline, retuned, candidates, pairs, mis_set, titles, reasons + [
            f"the re-tuned baseline fits within noise only with {names} beyond the stated uncertainty, and "
            f"{rival.key} is {retuned.bic - rival.bic:.1f} lower in BIC: the candidates are judged (rule 14)"])
        return v if v.outcome == "mechanism" else r1
    return _judge(baseline, ref, candidates, pairs, mis_set, titles, reasons)


def _judge(baseline, ref, candidates, pairs, mis_set, titles, reasons) -> Verdict:
    """Rules 2, 3, 6 and 7: the candidates (and pairs) against the reference ``ref``."""
    cands = sorted([c for c in candidates if np.isfinite(c.bic)], key=lambda c: c.bic)
    prs = sorted([p for p in pairs if np.isfinite(p.bic)], key=lambda c: c.bic)
    if not cands:
        return Verdict("unexplained", unexplained_headline(ref), "n/a", best=ref, reasons=("no candidate fitted",),
                       mis_set=tuple(mis_set))
    best = cands[0]
    runner = cands[1] if len(cands) > 1 else None
    d_ref = ref.bic - best.bic
    cv_ok = not (np.isfinite(best.cv) and np.isfinite(ref.cv)) or best.cv < ref.cv
    expl = explains(best, ref, baseline)
    distinct = runner is None or runner.bic - best.bic >= DELTA_BIC_DISTINCT
    reasons.append(f"best single candidate {best.key}: BIC {best.bic:.1f} vs re-tuned baseline {ref.bic:.1f} "
                   f"(delta {d_ref:.1f}), held-out chi2/cell {best.cv:.2f} vs {ref.cv:.2f}")
    if runner is not None:
        reasons.append(f"runner-up {runner.key}: BIC {runner.bic:.1f} (delta {runner.bic - best.bic:.1f})")
    # a pair, when one mechanism is not enough
    if prs and not expl:
        p = prs[0]
        if p.bic < best.bic - DELTA_BIC_NAME and explains(p, ref, baseline) and (not np.isfinite(p.cv) or p.cv < best.cv):
            keys = tuple(m.key for m in p.structure.mechanisms)
            head = "two mechanisms are missing: " + " and ".join(titles.get(k, k) for k in keys)
            reasons.append(f"pair {p.key}: BIC {p.bic:.1f} explains the residual; the best single does not")
            # rule 6: a pair without a held-out score has not shown that it predicts - not named
            if np.isfinite(p.cv) and np.isfinite(best.cv):
                return Verdict("mechanism", head, "moderate", named=keys, best=p, reasons=tuple(reasons),
                               mis_set=tuple(mis_set))
            reasons.append("the pair has no held-out score (the two singles' values combined, not fitted "
                           "jointly): not named")
    if d_ref >= DELTA_BIC_NAME and cv_ok and expl:
        keys = tuple(m.key for m in best.structure.mechanisms)
        name = " and ".join(titles.get(k, k) for k in keys)
        if distinct:
            conf = "high" if runner is None or runner.bic - best.bic >= DELTA_BIC_NAME else "moderate"
            return Verdict("mechanism", f"missing physics: {name}", conf, named=keys, best=best,
                           reasons=tuple(reasons), mis_set=tuple(mis_set))
        alts = tuple(m.key for m in runner.structure.mechanisms)
        alt_name = " and ".join(titles.get(k, k) for k in alts)
        return Verdict("mechanism", f"missing physics: either {name} or {alt_name} (these recordings cannot "
                       "tell them apart)", "low", named=keys, alternatives=alts, best=best, reasons=tuple(reasons),
                       mis_set=tuple(mis_set))
    part = removed_share(best, ref)
    left, before_n = findings(best), findings(ref, baseline)
    if (not expl and d_ref >= DELTA_BIC_NAME and cv_ok and distinct and part >= PARTIAL_FRACTION
            and left <= PARTIAL_FINDINGS * before_n):
        # rule 7: the clear best, most of the misfit removed, a residual left - named, in part, with low confidence
        keys = tuple(m.key for m in best.structure.mechanisms)
        name = " and ".join(titles.get(k, k) for k in keys)
        rest = unexplained_headline(best).replace("unexplained residual", "a residual", 1)
        reasons.append(f"{best.key} removes {100 * part:.0f} % of the excess chi2 and leaves {left} of {before_n} "
                       "findings: the best explanation, not a complete one")
        return Verdict("mechanism", f"missing physics, in part: {name} (it removes {100 * part:.0f} % of the misfit "
                       f"beyond noise; {rest} remains)", "low", named=keys, best=best, reasons=tuple(reasons),
                       mis_set=tuple(mis_set))
    if not expl:
        reasons.append("no candidate explains the residual")
    elif d_ref < DELTA_BIC_NAME:
        reasons.append("the best candidate does not improve enough on the re-tuned baseline")
    elif not cv_ok:
        reasons.append("the best candidate does not predict held-out speed bins better")
    return Verdict("unexplained", unexplained_headline(best if expl else ref), "n/a", best=best if expl else ref,
                   reasons=tuple(reasons), mis_set=tuple(mis_set))
