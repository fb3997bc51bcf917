"""``diagnose()``: from recordings and a baseline vehicle file to a verdict, fitted physics and the fit improvement.

The story (issue 5):

1. **Compare like with like** - features of the recordings per speed bin
   (:mod:`~carsway.diagnose.features`), the same features of the baseline model.
2. **Locate the mismatch** - the residual map with its significance
   (:mod:`~carsway.diagnose.residuals`) and the collapse tests in words
   (:mod:`~carsway.diagnose.collapse`); the track level and slope are fitted
   first (they are inputs, not vehicle physics).
3. **Say what physics was left out** - re-tune the file's parameters within
   their uncertainty (:mod:`~carsway.diagnose.retune`); fit the plausible
   catalogue mechanisms and pairs (:mod:`~carsway.diagnose.fit`) with the fast
   spectral model; refine the best by batched time simulation
   (:mod:`~carsway.diagnose.simbackend`); decide
   (:mod:`~carsway.diagnose.verdict`).
4. **Show the fit improve** - misfit before and after, with the model that
   the verdict names; the improved vehicle as a parameter file.

The entry point takes recordings and the baseline vehicle only: nothing else
about the vehicle that produced the recordings can reach the diagnosis.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import MISSING, dataclass, field, fields, replace
from itertools import combinations

import numpy as np

from carsway.channels import parse_channel
from carsway.diagnose._blas import blas_threads
from carsway.diagnose._pool import fork_map
from carsway.diagnose.catalogue import catalogue
from carsway.diagnose.challenge import MAX_CHALLENGE
from carsway.diagnose.collapse import CollapseResult, describe
from carsway.diagnose.config import DiagnoseConfig
from carsway.diagnose.features import FeatureSet, recording_features
from carsway.diagnose.fit import FitResult, evaluate, fit, recounted
from carsway.diagnose.predict import CorrectedPredictor, SpectralPredictor, Structure, mechanism_theta, retuned_params
from carsway.diagnose.refine import simulate_and_refine
from carsway.diagnose.simbackend import N_JOBS, NotSimulable, SimulationPredictor, simulation_available
from carsway.diagnose.retune import Sensitivity, mis_set, sensitivity
from carsway.diagnose.sensors import sensor_layout
from carsway.diagnose.verdict import Verdict, decide, retune_fits, spectral_gain, within_noise, withdrawn
from carsway.errors import CarswayError
from carsway.model.param_files import load_vehicle
from carsway.model.params import VehicleParams
from carsway.recording import Recording

SCHEMA = "carsway.diagnose/1"
#: Re-tuned parameters: at most this many in the re-tune stage, and this many alongside each candidate.
MAX_RETUNE = 4
CANDIDATE_RETUNE = 3
#: Candidates with a plausibility below this are not fitted (the signature rules them out).
MIN_PLAUSIBILITY = 0.12


@dataclass(frozen=True, eq=False)
class Diagnosis:
    """The result of :func:`diagnose` (machine-readable form: :meth:`to_dict`, schema ``carsway.diagnose/1``)."""

    verdict: Verdict
    vehicle: VehicleParams
    config: DiagnoseConfig
    recording: FeatureSet | None
    baseline: FitResult | None = None
    retuned: FitResult | None = None
    candidates: tuple = ()
    pairs: tuple = ()
    simulated: tuple = ()
    final: FitResult | None = None
    before: FitResult | None = None
    collapse: CollapseResult | None = None
    sensitivity: Sensitivity | None = None
    improved: VehicleParams | None = None
    named: tuple = ()
    notes: tuple = ()
    skipped_channels: tuple = ()
    sensors: tuple = ()
    timings: dict = field(default_factory=dict)
    oma: dict = field(default_factory=dict)
    partial: bool = False
    #: What the verdict rules were applied to (baseline, re-tuned baseline, candidates, pairs, mis-set
    #: parameters, titles): ``verdict.decide(**decision, params=vehicle)`` makes the verdict again, so
    #: that a change of the rules can be scored on stored diagnoses without simulating anew.
    decision: dict = field(default_factory=dict)
    #: The before/after models simulated at ``config.sim_report_s`` per speed bin for the report's overlays
    #: and the Sperling comparison: ``{"segment_s": s, "before": FeatureSet, "after": FeatureSet}`` (empty:
    #: the overlays are the finals' own features).
    overlay: dict = field(default_factory=dict)

    def __setstate__(self, state: dict) -> None:
        # a diagnosis pickled before a field was added (twin_suite.py --keep) gets the field's default
        for f in fields(self):
            if f.name not in state and f.default_factory is not MISSING:
                state[f.name] = f.default_factory()
            elif f.name not in state and f.default is not MISSING:
                state[f.name] = f.default
        self.__dict__.update(state)

    @property
    def outcome(self) -> str:
        return self.verdict.outcome

    @property
    def headline(self) -> str:
        return self.verdict.headline

    @property
    def misfit_before_db(self) -> float:
        """Misfit of the baseline beyond the estimation noise [dB] (ResidualMap.misfit_db)."""
        return self.before.misfit_db if self.before is not None else float("nan")

    @property
    def misfit_after_db(self) -> float:
        return self.final.misfit_db if self.final is not None else float("nan")

    def overlay_features(self) -> dict:
        """The features drawn as "before" and "after": the report simulation's, else the finals' own."""
        return {"before": self.overlay.get("before", None if self.before is None else self.before.model),
                "after": self.overlay.get("after", None if self.final is None else self.final.model)}

    def sperling_comparison(self) -> dict:
        """The carbody lateral Sperling index of the recording and of the models before/after, per speed bin.

        ``rows``: one per diagnosed speed bin and carbody channel; ``largest_before``/``largest_after``:
        the row of the largest ``|model - recording|``.  The index is the band-limited GB/T 5599 one of
        :func:`carsway.diagnose.features._sperling_by_bin` (mean over 5 s records), the models' from the
        report simulation (:attr:`overlay`).  It is shown beside the spectral misfit because the misfit
        counts only significant cells, while a Sperling index sums the whole 0.5-20 Hz band.
        """
        rec = self.recording
        feats = self.overlay_features()
        if rec is None or feats["after"] is None:
            return {}
        rows = []
        for i, b in enumerate(rec.bins):
            if b.status != "ok":
                continue
            for j, ch in enumerate(rec.channels):
                w = float(rec.sperling[i, j])
                if not np.isfinite(w):
                    continue
                row = {"speed_bin": b.label, "speed_kmh": b.speed_mps * 3.6, "channel": ch, "recording": w}
                for k, fs in feats.items():
                    row[k] = float(fs.sperling[i, j]) if fs is not None else float("nan")
                rows.append(row)
        # how long the drawn models were simulated per bin (None: from the spectral model, not simulated)
        simulated = self.final is not None and self.final.backend == "simulation"
        out = {"segment_s": self.overlay.get("segment_s", self.config.sim_segment_s if simulated else None),
               "rows": rows}
        for k in ("before", "after"):
            ok = [r for r in rows if np.isfinite(r[k])]
            if ok:
                r = max(ok, key=lambda r: abs(r[k] - r["recording"]))
                out[f"largest_{k}"] = {**r, "difference": r[k] - r["recording"]}
        return out

    def redecided(self, vehicle: VehicleParams | None = None) -> "Diagnosis":
        """The diagnosis with its verdict made again by the current rules from :attr:`decision`.

        Only the verdict, the final structure and the named mechanisms change (the improved vehicle file
        and the report are not rebuilt): for scoring a change of :mod:`carsway.diagnose.verdict` on
        stored diagnoses (``benchmarks/twin_suite.py --rescore``).  ``vehicle``: the baseline, for a
        diagnosis stored without it.
        """
        params = vehicle if vehicle is not None else self.vehicle
        if not self.decision:
            return self
        chans = self.recording.channels if self.recording is not None else ()
        dec = dict(self.decision)
        if "signature" not in dec and self.collapse is not None:   # stored before rule 8
            dec["signature"] = self.collapse.signature
        def count(f):  # with the current parameter count (fit.model_parameters)
            return f if f is None or not chans else recounted(f, params, chans)

        for key in ("baseline", "retuned"):
            dec[key] = count(dec[key])
        for key in ("candidates", "pairs"):
            dec[key] = tuple(count(f) for f in dec[key])
        simulated = dec["baseline"] is not None and dec["baseline"].backend == "simulation"
        if "spectral_gain" not in dec and simulated and self.baseline is not None:   # stored before rule 10
            dec["spectral_gain"] = spectral_gain(count(self.baseline), count(self.retuned),
                                                 [count(f) for f in self.candidates])
        v = decide(**dec, params=params)
        final = v.best if v.best is not None else self.before
        # the report simulation drew the stored final, which the rules may replace: dropped
        return replace(self, vehicle=params, verdict=v, final=final, named=tuple(_named(final, v, params)),
                       overlay={})

    def to_pandas(self):
        import pandas as pd

        rows = [f.summary() for f in ((self.baseline, self.retuned) + tuple(self.candidates) + tuple(self.pairs)
                                      + tuple(self.simulated)) if f is not None]
        return pd.DataFrame(rows)

    def to_dict(self) -> dict:
        from carsway import __version__

        def fr(f):
            if f is None:
                return None
            d = f.summary()
            d["lsd_by_channel_db"] = dict(zip(f.residuals.channels, f.residuals.lsd_by("channel").tolist()))
            return d

        rec = self.recording
        return {
            "schema": SCHEMA,
            "carsway_version": __version__,
            "vehicle": {"name": self.vehicle.name, "file": self.vehicle.source_path},
            "outcome": self.outcome,
            "headline": self.headline,
            "confidence": self.verdict.confidence,
            "partial": self.partial,
            "verdict": self.verdict.to_dict(),
            "named": list(self.named),
            "findings": [] if self.collapse is None else list(self.collapse.sentences),
            "collapse": None if self.collapse is None else self.collapse.to_dict(),
            "misfit": {"before_db": self.misfit_before_db, "after_db": self.misfit_after_db,
                       "before_lsd_db": None if self.before is None else self.before.lsd_db,
                       "after_lsd_db": None if self.final is None else self.final.lsd_db,
                       "before_chi2": None if self.before is None else self.before.chi2,
                       "after_chi2": None if self.final is None else self.final.chi2,
                       "n_cells": None if self.final is None else self.final.n_cells,
                       "backend": None if self.final is None else self.final.backend,
                       # the noise test (verdict.within_noise) adds this tolerance to every cell's sigma; the
                       # misfit above does not, so "within noise" and a misfit above 0 dB can stand together
                       "model_form_floor_db": self.config.floor_db},
            "baseline": fr(self.baseline),
            "retuned": fr(self.retuned),
            "candidates": [fr(c) for c in self.candidates],
            "pairs": [fr(p) for p in self.pairs],
            "simulated": [fr(p) for p in self.simulated],
            "final": fr(self.final),
            "before": fr(self.before),
            "sensitivity": None if self.sensitivity is None else self.sensitivity.to_dict(),
            # the evidence of rules 10 and 11 for a name made by simulation (verdict.py)
            "checks": {"spectral_gain": (self.decision or {}).get("spectral_gain"),
                       "challenge": (self.decision or {}).get("challenge")},
            "mis_set": list(self.verdict.mis_set),
            # moved beyond the stated uncertainty by a re-tune that did not remove the residual (verdict rule 15)
            "moved": list(getattr(self.verdict, "moved", ())),
            "speed_bins": [] if rec is None else [b.to_dict() for b in rec.bins],
            "channels": [] if rec is None else list(rec.channels),
            "sensors": [s.to_dict() for s in self.sensors],
            "skipped_channels": [{"channel": c, "reason": r} for c, r in self.skipped_channels],
            "notes": list(self.notes),
            "settings": self.config.to_dict(),
            "timings_s": self.timings,
            "oma": self.oma,
            "sperling": self.sperling_comparison(),
        }


# --------------------------------------------------------------------------- inputs


def _as_recordings(recordings) -> list[Recording]:
    if isinstance(recordings, Recording):
        return [recordings]
    recs = list(recordings)
    if not recs:
        raise CarswayError("diagnose: no recordings given")
    for r in recs:
        if not isinstance(r, Recording):
            raise CarswayError(f"diagnose takes Recording objects (read logs with carsway.ingest.read_log), "
                               f"got {type(r).__name__}")
    return recs


def _common_lateral(recs) -> list[str]:
    names = [c for c in recs[0].channel_names if all(c in r.channels for r in recs[1:])]
    return names


def _has_speed(rec: Recording) -> bool:
    if rec.gps is None or len(rec.gps) == 0:
        return False
    sp = np.asarray(rec.gps.speed_mps, float)
    return bool(np.isfinite(sp).any() and np.nanmax(sp) > 0)


def _partial(verdict_text: str, params, config, notes, rec=None, skipped=(), sensors=(), timings=None):
    v = Verdict("not_diagnosed", verdict_text, "n/a")
    return Diagnosis(v, params, config, rec, notes=tuple(notes), skipped_channels=tuple(skipped),
                     sensors=tuple(sensors), timings=timings or {}, partial=True)


# --------------------------------------------------------------------------- the diagnosis


def diagnose(recordings, vehicle, config: DiagnoseConfig | None = None, progress=None) -> Diagnosis:
    """Diagnose what the baseline vehicle model misses, from recordings alone.

    Parameters
    ----------
    recordings : Recording or sequence of Recording
        Field-test runs (one or several passes) with lateral accelerations and GPS speed.
    vehicle : str, path or VehicleParams
        The baseline vehicle (a preset name or a parameter file).
    config : DiagnoseConfig, optional
    progress : callable(str), optional
        Called with a short message at every stage.

    Returns
    -------
    Diagnosis
        ``partial`` is true (with the reasons in ``notes``) when only part of
        the diagnosis could be made: no GPS speed, no channel the model can
        reproduce, or no speed bin with enough data.

    Raises
    ------
    CarswayError
        No recordings, or an unreadable vehicle file.
    """
    config = config or DiagnoseConfig()
    say = progress or (lambda msg: None)
    t_start = time.perf_counter()
    timings = {}
    recs = _as_recordings(recordings)
    params = load_vehicle(vehicle)
    notes = []
    channels = _common_lateral(recs)
    layout = sensor_layout(params, channels, config.sensors)
    for ch, why in layout.skipped:
        notes.append(f"{ch}: not diagnosed ({why})")
    if not layout.sensors:
        msg = (f"the vehicle file {params.source_path or params.name} does not match the recorded channels "
               f"{channels}: none is a lateral carbody, bogie or axle-box channel the model can reproduce; "
               "map the channels to canonical names (--channel) or give sensor positions (--sensors)")
        return _partial(msg, params, config, notes, skipped=layout.skipped, timings=timings)
    speedless = [i for i, r in enumerate(recs) if not _has_speed(r)]
    if speedless:
        which = ", ".join(recs[i].metadata.get("source", f"recording {i + 1}") for i in speedless)
        notes.append(f"{which}: no GPS speed; the model cannot be run without the speed, so these recordings "
                     "give only speed-independent results (pass --gps with a GPS log)")
        recs = [r for i, r in enumerate(recs) if i not in speedless]
        if not recs:
            return _partial("not diagnosed: the recording has no speed (no GPS track with speed); pass the GPS "
                            "log with --gps so that each stretch can be compared with the model at its speed",
                            params, config, notes, skipped=layout.skipped, sensors=layout.sensors,
                            timings=timings)
    from carsway.diagnose.simbackend import WALL

    w0 = dict(WALL)
    with blas_threads(1), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        out = _diagnose(recs, params, layout, config, notes, say, timings, t_start)
    timings["in_simulation"] = WALL["simulate_s"] - w0["simulate_s"]
    timings["simulated_member_s"] = WALL["member_s"] - w0["member_s"]
    return out


def _diagnose(recs, params, layout, config, notes, say, timings, t_start) -> Diagnosis:
    say("features of the recordings")
    t = time.perf_counter()
    rec = recording_features(recs, layout.channels, config)
    timings["features"] = time.perf_counter() - t
    for b in rec.bins:
        if b.status != "ok":
            notes.append(f"not diagnosed: {b.message}")
    ok = rec.ok_bins()
    if not ok.any():
        return _partial("not diagnosed: no speed bin has enough constant-speed running "
                        f"(at least {config.min_segments} Welch segments of {config.segment_s:g} s)",
                        params, config, notes, rec=rec, skipped=layout.skipped, sensors=layout.sensors,
                        timings=timings)
    if len(rec.bins) and ok.sum() < 2:
        notes.append("only one speed bin can be diagnosed: speed trends and held-out speed bins are not available")
    spec_pred = SpectralPredictor(params, layout, rec, config)
    base = Structure()
    # --- 1-2: baseline, nuisance (track level/slope, noise floors) ------------------------------
    say("baseline model and the track level")
    t = time.perf_counter()
    full = np.ones((len(rec.bins), len(rec.channels), len(rec.band_edges_hz) - 1), bool)
    ev = evaluate(spec_pred, rec, base, config, {}, full)
    mask = ev.residuals.valid.copy()
    if not mask.any():
        return _partial("not diagnosed: no cell of the residual map can be evaluated (the model is unstable "
                        "at every recorded speed, or the bands lie outside the track spectrum)", params, config,
                        notes + list(ev.model.notes), rec=rec, skipped=layout.skipped, sensors=layout.sensors,
                        timings=timings)
    free_nuis = ["track.level", "track.slope"] + [f"noise.{c}" for c in rec.channels]
    nuis = fit(spec_pred, rec, base, config, mask, free=free_nuis, cv=False, robust=True)
    pred = spec_pred
    use_sim = config.backend != "spectral" and simulation_available()
    if config.backend == "simulation" and not use_sim:
        notes.append("the time simulation is not available: the spectral model is used throughout")
    sim = None
    if use_sim:
        say("time simulation of the baseline")
        sim = SimulationPredictor(params, layout, rec, config)
        # the reference of the correction: twice the final segments (its noise enters every comparison)
        sim_feats, sim_stable = sim.features_many([(base, nuis.theta)], segment_s=2 * config.sim_segment_s)[0]
        spec_feats, _ = spec_pred.features(base, nuis.theta)
        pred = CorrectedPredictor(spec_pred, spec_feats, sim_feats)
        ok_sim = np.isfinite(pred.ratio) & sim_stable[:, None, None]
        mask = mask & ok_sim
        nuis = fit(pred, rec, base, config, mask, theta0=nuis.theta, free=free_nuis, cv=False, robust=True)
    nuis = _with_cv(pred, rec, base, config, mask, nuis, free_nuis)
    timings["baseline"] = time.perf_counter() - t
    col0 = describe(nuis.residuals, rec, nuis.model)
    # --- 3a: re-tune ---------------------------------------------------------------------------------
    say("re-tuning the file's parameters within their uncertainty")
    t = time.perf_counter()
    sens, top, retuned = None, [], None
    if not within_noise(nuis):
        sens = sensitivity(pred, rec, mask, nuis.theta, n_jobs=N_JOBS)
        top = sens.top(MAX_RETUNE)
        if top:
            retuned = fit(pred, rec, Structure(retune=tuple(top)), config, mask, theta0=nuis.theta, max_nfev=6,
                          cv=not use_sim)
    timings["retune"] = time.perf_counter() - t
    ref = retuned if retuned is not None else nuis
    mis = mis_set(params, ref.theta, ref.sd) if retuned is not None else []
    # --- 3b: candidates ----------------------------------------------------------------------------------
    cands, pairs = [], []
    if not within_noise(ref):
        say("fitting candidate mechanisms")
        t = time.perf_counter()
        cands = _fit_candidates(pred, rec, config, mask, ref, col0.signature, layout.channels, top, notes,
                                cv=not use_sim)
        # with the simulation the pairs and the held-out scores are made there
        pairs = _fit_pairs(pred, rec, config, mask, ref, cands, top) if config.fit_pairs and not use_sim else []
        timings["candidates"] = time.perf_counter() - t
    titles = {m.key: m.title for m in catalogue(layout.channels)}
    verdict = decide(nuis, retuned, cands, pairs, mis, titles, params=params, signature=col0.signature)
    decision = {"baseline": nuis, "retuned": retuned, "candidates": tuple(cands), "pairs": tuple(pairs),
                "mis_set": tuple(mis), "titles": titles, "signature": col0.signature}
    before, final = nuis, (verdict.best if verdict.best is not None else ref)
    sim_cands, sim_pairs = [], []
    # --- 4: simulation (refinement and the decision) ---------------------------------------------------------
    if use_sim and verdict.outcome != "nothing_missing" or (use_sim and retuned is not None):
        say("time simulation of the candidates")
        t = time.perf_counter()
        res = simulate_and_refine(params, layout, rec, config, mask, nuis, ref, verdict, cands, pairs, titles,
                                  notes, sim=sim, sig=col0.signature,
                                  retune_names=tuple(sens.top(MAX_CHALLENGE)) if sens is not None else ())
        if res is not None:
            verdict, before, final, sim_cands, sim_pairs, decision = res
        timings["simulation"] = time.perf_counter() - t
    elif use_sim:
        before = final = nuis
    overlay = {}
    if use_sim and _wants_report_simulation(before, final, config):
        say(f"simulating the before/after models for the report ({config.sim_report_s:g} s per speed bin)")
        t = time.perf_counter()
        overlay = _report_simulation(sim, before, final, config, notes)
        timings["report_simulation"] = time.perf_counter() - t
    improved = _improved_vehicle(params, final, verdict, notes, (decision or {}).get("challenge"))
    named = _named(final, verdict, params)
    say("operational modal analysis of the recorded swaying")
    t = time.perf_counter()
    oma = _oma(rec, config, spec_pred, nuis.theta, notes)
    timings["oma"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t_start
    return Diagnosis(verdict=verdict, vehicle=params, config=config, recording=rec, baseline=nuis, retuned=retuned,
                     candidates=tuple(cands), pairs=tuple(pairs), simulated=tuple(sim_cands) + tuple(sim_pairs),
                     final=final, before=before, collapse=col0,
                     sensitivity=sens, improved=improved, named=tuple(named), notes=tuple(notes),
                     skipped_channels=layout.skipped, sensors=layout.sensors, timings=timings, oma=oma,
                     decision=decision, overlay=overlay)


def _wants_report_simulation(before, final, config) -> bool:
    """A report simulation is made for a simulated final model and a report length beyond the finals'."""
    return (before is not None and final is not None and final.backend == "simulation"
            and config.sim_report_s > config.sim_segment_s)


def _report_simulation(sim, before, final, config, notes) -> dict:
    """The before/after models simulated at ``config.sim_report_s`` per speed bin (Diagnosis.overlay).

    Only for the report: the verdict and the misfit numbers stay those of the finals (``sim_segment_s``),
    so that the suite's scores do not depend on it.  Called only where :func:`_wants_report_simulation`.
    """
    items = [(before.structure, before.theta)] + ([] if final is before else [(final.structure, final.theta)])
    try:
        feats = sim.features_many(items, segment_s=config.sim_report_s)
    except NotSimulable as exc:
        notes.append(f"report simulation not made: {exc}")
        return {}
    return {"segment_s": float(config.sim_report_s), "before": feats[0][0], "after": feats[-1][0]}


def _oma(rec, config, spec_pred, theta, notes) -> dict:
    """Measured modes (SSI-COV, random decrement) per speed bin beside the baseline's least-damped modes."""
    from carsway.diagnose.features import reference_channel
    from carsway.diagnose.oma import oma_of_series
    from carsway.model.stability import frequency_damping

    lat = [c for c in rec.channels if parse_channel(c).body == "carbody"] or list(rec.channels)
    try:
        out = oma_of_series(list(rec.series), config.fs_hz, rec.windows, rec.bins, lat, config.segment_s,
                            reference_channel(lat))
        resp = spec_pred.response(Structure(), theta)
    except (CarswayError, np.linalg.LinAlgError, ValueError) as exc:
        notes.append(f"operational modal analysis not made: {exc}")
        return {}
    for i, b in enumerate(rec.bins):
        if b.label not in out:
            continue
        f, z = frequency_damping(resp.eigenvalues[i])
        sel = (f >= 0.3) & (f <= 3.0) & (resp.eigenvalues[i].imag > 0)
        order = np.argsort(z[sel])[:3]
        out[b.label]["model"] = [{"freq_hz": float(f[sel][k]), "damping_ratio": float(z[sel][k])} for k in order]
    return out


def _with_cv(pred, rec, structure, config, mask, fr, free):
    """The fit result with its held-out score (two folds over speed bins)."""
    from carsway.diagnose.fit import Objective, _cross_validate

    obj = Objective(pred, rec, structure, config, fr.theta, free, mask)
    cv = _cross_validate(obj, obj.u0(), mask, rec)
    return replace(fr, cv=cv)


def _free(structure: Structure) -> list[str]:
    """What a candidate fit moves: the mechanisms' parameters and the track level (the rest stays re-tuned)."""
    out = ["track.level"]
    for m in structure.mechanisms:
        out += [f"{m.key}.{p.name}" for p in m.parameters]
    return out


#: Candidates whose held-out score is computed (the best by BIC; the score costs two refits each).
CV_TOP = 3


def _fit_candidates(pred, rec, config, mask, ref, sig, channels, top, notes, cv: bool = True) -> list[FitResult]:
    """Every applicable, plausible mechanism fitted with the spectral model (independent fits: they run
    over the simulation's processes, ``simbackend.N_JOBS``; on the 2-core benchmark 34 s in turn, 17 s so)."""
    retune = tuple(top[:CANDIDATE_RETUNE])
    structures = [Structure(mechanisms=(m,), retune=retune) for m in catalogue(channels)
                  if m.applicable(pred.params, channels)[0] and m.plausibility(sig) >= MIN_PLAUSIBILITY]

    def one(i):
        st = structures[i]
        try:
            return fit(pred, rec, st, config, mask, theta0=ref.theta, free=_free(st), cv=False, max_nfev=6)
        except (CarswayError, np.linalg.LinAlgError, ValueError) as exc:
            return f"candidate {st.mechanisms[0].key} could not be fitted: {exc}"

    out = []
    for r in fork_map(one, len(structures), N_JOBS):
        if isinstance(r, str):
            notes.append(r)
        else:
            out.append(r)
    return _cv_top(pred, rec, config, mask, out) if cv else sorted(out, key=lambda f: f.bic)


def _cv_top(pred, rec, config, mask, fits) -> list[FitResult]:
    ranked = sorted(fits, key=lambda f: f.bic)
    done = [_with_cv(pred, rec, f.structure, config, mask, f, _free(f.structure)) for f in ranked[:CV_TOP]]
    return done + ranked[CV_TOP:]


def _fit_pairs(pred, rec, config, mask, ref, cands, top, n_best: int = 3) -> list[FitResult]:
    best = sorted(cands, key=lambda c: c.bic)[:n_best]
    out = []
    for a, b in combinations(best, 2):
        ma, mb = a.structure.mechanisms[0], b.structure.mechanisms[0]
        st = Structure(mechanisms=(ma, mb), retune=tuple(top[:CANDIDATE_RETUNE]))
        th = dict(ref.theta)
        th.update({k: v for k, v in a.theta.items() if k.startswith(ma.key + ".")})
        th.update({k: v for k, v in b.theta.items() if k.startswith(mb.key + ".")})
        try:
            out.append(fit(pred, rec, st, config, mask, theta0=th, free=_free(st), cv=False, max_nfev=8))
        except (CarswayError, np.linalg.LinAlgError, ValueError):
            continue
    return _cv_top(pred, rec, config, mask, out)[:1] + sorted(out, key=lambda f: f.bic)[1:] if out else []


def _improved_vehicle(params, final, verdict, notes, challenge=None):
    """The baseline file with the re-tuned values and the named mechanisms' parameters (if expressible).

    Where rule 12 withdrew a name for a re-tune that fits within noise, or rule 13 found one (verdict.py),
    the file carries that re-tune: the challenger's parameter at its grid value (``challenge.challengers``),
    the value that was simulated and fitted (rule 13's estimate between grid points is reported, not run).
    """
    if final is None or verdict.outcome == "not_diagnosed":
        return None
    theta = dict(final.theta)
    if retune_fits(verdict, challenge):
        d, x = challenge["parameter"], challenge["x"]
        theta[f"retune.{d}"] = challenge["value"]
        notes.append(f"the improved file re-tunes {d} by {x:+g} stated uncertainties (the second-track "
                     f"check's grid point that fits; verdict rule {12 if withdrawn(verdict.reasons) else 13})")
    p = retuned_params(params, theta)
    for m in final.structure.mechanisms:
        q = m.vehicle(p, mechanism_theta(final.theta, m))
        if q is None:
            notes.append(f"{m.key}: the vehicle parameter file cannot express this mechanism; "
                         "the improved file leaves it out")
            continue
        p = q
    return p.replace(name=f"{params.name}-diagnosed",
                     description=f"{params.description} - after carsway diagnose: {verdict.headline}")


def _named(final, verdict, params) -> list[dict]:
    out = []
    if final is None or verdict.outcome != "mechanism":
        return out
    for m in final.structure.mechanisms:
        th = mechanism_theta(final.theta, m)
        sd = {k[len(m.key) + 1:]: v for k, v in final.sd.items() if k.startswith(m.key + ".")}
        try:
            text = m.describe(th, sd, params)
        except TypeError:
            text = m.describe(th, sd)
        out.append({"key": m.key, "title": m.title, "parameters": th, "sd": sd, "description": text,
                    "notes": m.notes})
    return out
