"""Twin-experiment suite of ``carsway diagnose``: hidden mechanisms, blind diagnoses, the score table.

    .venv/bin/python benchmarks/twin_suite.py [--cases 104] [--out twin-results.csv] [--resume]
    .venv/bin/python benchmarks/twin_suite.py --out b.csv --reverse --others a.csv   # a second process

Every case is a truth vehicle (carsway.diagnose.twin.make_case: nothing hidden, a mis-set parameter,
one catalogue mechanism with random parameters, two at once, or a change outside the catalogue),
simulated along a speed profile with plateaus at 100-200 km/h on a track whose level and slope differ
from the assumed spectrum, with sensor noise and GPS jitter.  The diagnosis gets the scrubbed
recording and the baseline vehicle file only.  Cases are simulated in batches sharing one track
(:func:`batch_plan`: a case's batch and track follow from ``--cases`` and ``--seed-base`` alone, and a
batch is always simulated whole, so a case's recording is the same whichever process runs it, in
whatever order, with or without ``--only`` or ``--resume``); rows are appended to the CSV as they
finish (``--resume`` skips the cases already there), and the table is printed at the end (also with
``--table`` alone).  With ``--keep DIR`` each diagnosis' decision inputs are stored, and ``--rescore DIR``
scores them again under the current verdict rules in seconds (a change of carsway/diagnose/verdict.py
needs no new simulation; any other change does), but for rule 11's check of a confident name stored
before that rule, which is simulated then (:func:`challenged`).  ``--losses DIR`` says, for each stored
single-mechanism case, where its hidden mechanism dropped out (:func:`loss_stage`: not fitted, not
simulated, not scanned, not refined, beaten, refused by the verdict rules, or named).
"""

from __future__ import annotations

import argparse
import gzip
import pickle
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from carsway.diagnose import DiagnoseConfig
from carsway.diagnose._blas import blas_threads
from carsway.diagnose.twin import (
    MECHANISM_CASES,
    OUTSIDE_CASES,
    PARAMETER_CASES,
    make_case,
    plateau_profile,
    run_case,
    save_recording_npz,
    score,
    score_table,
    simulate_cases,
    twin_baseline,
)

SPEEDS_KMH = (100, 140, 160, 185, 200)
HOLD_S = 90.0
BATCH = 8
COLUMNS = ["case", "kind", "truth", "outcome", "named", "confidence", "right", "wrong_name", "mis_set_found",
           "parameter_error", "misfit_before_db", "misfit_after_db", "misfit_ratio", "time_s", "recording_sim_s",
           "truth_values", "named_values", "code", "mis_set"]


def code_version() -> str:
    """The commit of the carsway that runs (``+dirty`` with uncommitted changes), so that rows of a CSV
    written by several versions can be told apart; ``unknown`` outside a git checkout."""
    import carsway

    where = Path(carsway.__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "-C", str(where), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(where), "status", "--porcelain", "--", "."], capture_output=True,
                               text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return rev + ("+dirty" if dirty else "")


def case_list(n: int, kinds=None, seed0: int = 1000) -> list[tuple[str, int, object]]:
    """(kind, seed, which) for ``n`` cases: 15 % null, 15 % parameter, 45 % mechanism, 12 % pair, 13 % outside;
    the seeds are ``seed0``, ``seed0 + 1``, ... (a new ``seed0`` gives cases no rule was tuned on)."""
    only = kinds
    kinds = []
    n_null, n_par, n_pair, n_out = round(0.15 * n), round(0.15 * n), round(0.12 * n), round(0.13 * n)
    n_mech = n - n_null - n_par - n_pair - n_out
    kinds += [("null", None)] * n_null
    kinds += [("parameter", PARAMETER_CASES[i % len(PARAMETER_CASES)]) for i in range(n_par)]
    kinds += [("mechanism", MECHANISM_CASES[i % len(MECHANISM_CASES)]) for i in range(n_mech)]
    kinds += [("pair", ("yaw_damper_unloading", "conicity") if i % 2 == 0 else None) for i in range(n_pair)]
    kinds += [("outside", list(OUTSIDE_CASES)[i % len(OUTSIDE_CASES)]) for i in range(n_out)]
    out = [(k, seed0 + i, w) for i, (k, w) in enumerate(kinds)]
    # run order: the kinds interleaved in proportion, so that any prefix of the run (a suite stopped early,
    # then --resume) is a fair mix of null, parameter, mechanism, pair and outside cases
    count = {k: sum(1 for c in out if c[0] == k) for k, _ in kinds}
    rank, seen = [], {}
    for c in out:
        seen[c[0]] = seen.get(c[0], 0) + 1
        rank.append((seen[c[0]] - 0.5) / count[c[0]])
    out = [c for _, c in sorted(zip(rank, out), key=lambda t: t[0])]
    return out if only is None else [c for c in out if c[0] in only or c[2] in only or f"{c[0]}-{c[1]}" in only]


def batch_plan(n: int, seed0: int = 1000) -> list[tuple[list, dict]]:
    """The batches of the full suite of ``n`` cases from ``seed0``, each with the track its cases share.

    Batches are ``BATCH`` consecutive cases of :func:`case_list`'s run order; batch ``j`` gets the ``j``-th
    (level, slope) draw of ``default_rng(|seed0 - 1000|)`` and its first case's seed as the track
    realisation.  Nothing here depends on which cases are still to run, so ``--only``, ``--resume``,
    ``--reverse`` and a second process give every case the recording a single run from scratch gives it
    (before this plan the track followed the batches as run, which two processes made differently).
    """
    full = case_list(n, None, seed0)
    rng = np.random.default_rng(abs(seed0 - 1000))  # seed0 1000: as in the first runs
    plan = []
    for b in range(0, len(full), BATCH):
        level, slope = float(np.exp(rng.uniform(np.log(0.6), np.log(1.8)))), float(rng.uniform(-0.3, 0.3))
        plan.append((full[b:b + BATCH], {"level": level, "slope": slope, "seed": int(full[b][1])}))
    return plan


def _read(path: Path) -> pd.DataFrame:
    """One rows CSV of the suite (an empty field is missing, "-" and "None" are text)."""
    return pd.read_csv(path, keep_default_na=False, na_values=[""])


def read_rows(paths) -> pd.DataFrame:
    """The rows of the CSVs of one run (its processes), each case once."""
    return pd.concat([_read(q) for q in paths if q.exists()]).drop_duplicates("case")


def _done(paths) -> set:
    return {c for q in paths if q.exists() for c in _read(q)["case"]}


def _stored(folder: Path):
    """The diagnoses stored with ``--keep`` in ``folder`` (our own files: never point this at files of others)."""
    for q in sorted(folder.glob("*.pkl.gz")):
        with gzip.open(q, "rb") as fh:
            yield pickle.load(fh)


def keep_diagnosis(folder: Path, truth, diag) -> None:
    """Store what the verdict was made from (``Diagnosis.decision``), for ``--rescore``, as <case>.pkl.gz."""
    rec = None if diag.recording is None else replace(diag.recording, series=(), windows=pd.DataFrame())
    small = replace(diag, vehicle=None, improved=None, recording=rec)
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / f".{truth.case}.pkl.gz.part"
    with gzip.open(tmp, "wb") as fh:
        pickle.dump({"truth": replace(truth, params=None), "diagnosis": small}, fh, protocol=pickle.HIGHEST_PROTOCOL)
    tmp.replace(folder / f"{truth.case}.pkl.gz")


def at_floor(diag, floor_db: float):
    """``diag`` with every fit of its decision re-evaluated at another model-form floor [dB].

    The residual maps, chi^2 (band levels and amplitude contrasts, as refine._chi2) and BIC are
    recomputed from the stored model and recording features; the fitted values stay those fitted at the
    run's floor, so this approximates a run at ``floor_db`` (an experiment, not a result).
    """
    from carsway.diagnose.refine import _chi2

    rec, cfg = diag.recording, replace(diag.config, floor_db=floor_db)

    def again(fr):
        if fr is None or fr.model is None:
            return fr
        mask = fr.residuals.valid
        chi2, n, rm = _chi2(rec, fr.model, fr.stable, fr.theta, cfg, mask, profile=False)
        return replace(fr, chi2=chi2, n_cells=n, bic=chi2 + fr.n_params * np.log(max(n, 2)), residuals=rm,
                       misfit_db=rm.misfit_db(mask))

    dec = dict(diag.decision)
    for key in ("baseline", "retuned"):
        dec[key] = again(dec[key])
    for key in ("candidates", "pairs"):
        dec[key] = tuple(again(f) for f in dec[key])
    return replace(diag, decision=dec, before=dec["baseline"])


def challenged(diag, base):
    """``diag`` with the second-track check (:func:`carsway.diagnose.challenge.challenge`) made now, where
    its verdict wants one (rules 11-13) and it was stored without it, with the check of another name (the
    rescore's rules can choose another), with other challengers (before stop 21: four parameters, and
    only for confident names) or without rule 13's estimate (before stop 22) where rule 13 reads it.

    The one part of a rescore that simulates (about 25-50 s a case).  The check's residual mask is rebuilt
    from the stored maps (the cells valid in both the simulated reference and the spectral baseline),
    which may differ from the run's in a cell whose model was unstable.
    """
    from carsway.diagnose.challenge import MAX_CHALLENGE, challenge, retune_check, screen_bins
    from carsway.diagnose.sensors import sensor_layout
    from carsway.diagnose.simbackend import SimulationPredictor
    from carsway.diagnose.verdict import challenge_wanted, reference, retune_wanted, withdrawn

    dec = diag.decision
    if not dec or diag.recording is None or dec["baseline"] is None or dec["baseline"].backend != "simulation":
        return diag
    v = diag.verdict
    names = diag.sensitivity.top(MAX_CHALLENGE) if diag.sensitivity is not None else []
    stored = dec.get("challenge") or {}
    named = v.best
    if withdrawn(v.reasons):     # rule 12 withdrew the stored check's name (to "nothing is missing" or "unexplained")
        named = next((c for c in tuple(dec["candidates"]) + tuple(dec["pairs"]) if c.key == stored.get("named")),
                     None)
    if named is None or not (challenge_wanted(v) or retune_wanted(v) or withdrawn(v.reasons)):
        return diag
    if (stored.get("named") == named.key and stored.get("names") == list(names)
            and (challenge_wanted(v) or "estimate" in stored)):   # checked
        return diag
    ref = reference(dec["baseline"], dec["retuned"])
    rec, cfg = diag.recording, diag.config
    mask = ref.residuals.valid & (diag.baseline.residuals.valid if diag.baseline is not None else True)
    sim = SimulationPredictor(base, sensor_layout(base, rec.channels, cfg.sensors), rec, cfg)
    if challenge_wanted(v) or withdrawn(v.reasons):
        ch = challenge(sim, rec, cfg, mask, base, ref, named, names)
    else:   # rule 13, as the simulation stage runs it (refine.simulate_and_refine)
        ch = retune_check(sim, rec, cfg, mask, base, ref, names, screen_bins(diag.baseline, mask))
    return replace(diag, decision={**dec, "challenge": ch}).redecided(base)


def scored_row(truth, diag) -> dict:
    """:func:`score` with the truth's and the named values as text (the CSV's ``truth_values``, which the
    table reads for the outside cases' moved parameters, and ``named_values``)."""
    row = score(truth, diag)
    row["truth_values"] = str({k: round(v, 6) if isinstance(v, float) else v for k, v in truth.values.items()})
    row["named_values"] = str([{k: round(v, 6) for k, v in n["parameters"].items()} for n in diag.named])
    return row


def rescore(folder: Path, floor_db: float | None = None) -> pd.DataFrame:
    """Rows of the stored diagnoses of ``folder`` with the residual maps and the verdict made again by the
    current rules (:func:`at_floor`, at the run's floor or at ``floor_db``; the fitted values, and the
    choices the run made from its maps - the speed bins scanned, the candidates simulated - stay).  A
    confident name stored without rule 11's check gets it now (:func:`challenged`, a simulation)."""
    base = twin_baseline("original")
    rows = []
    for kept in _stored(folder):
        diag = kept["diagnosis"]
        if diag.decision and diag.recording is not None:
            # the residual maps again by the current rules (significance, clusters), at the run's floor or another
            diag = at_floor(diag, diag.config.floor_db if floor_db is None else floor_db)
        diag = diag.redecided(base)
        checked = challenged(diag, base)
        if checked is not diag:
            ch = checked.decision["challenge"]
            print(f"  {kept['truth'].case}: second-track check simulated ({ch['named']}: gain {ch['gain']:.1f}, "
                  f"margin {ch['margin']:.1f})", file=sys.stderr, flush=True)
            diag = checked
        row = scored_row(kept["truth"], diag)
        row["code"] = code_version() + " (re-decided" + ("" if floor_db is None else f", floor {floor_db:g} dB") + ")"
        rows.append(row)
    if not rows:
        raise SystemExit(f"twin_suite: no stored diagnosis (*.pkl.gz) in {folder}; run the suite with --keep first")
    return pd.DataFrame(rows).reindex(columns=COLUMNS)


def run(n_cases: int, out: Path, resume: bool, save: Path | None = None, only=None, reverse: bool = False,
        others=(), keep: Path | None = None, seed0: int = 1000) -> pd.DataFrame:
    base = twin_baseline("original")
    done = _done([out] if resume else []) | _done(others)
    wanted = {f"{k}-{s}" for k, s, _ in case_list(n_cases, only, seed0)} - done
    # every batch is simulated whole, also when only some of its cases are still to run: its members share
    # the smallest internal step any of them needs (carsway.model.simulation._step_limit), so a part of a
    # batch can be simulated with another step and give other recordings
    plan = [(cases, [c for c in cases if f"{c[0]}-{c[1]}" in wanted], track)
            for cases, track in batch_plan(n_cases, seed0)]
    plan = [(cases, todo, track) for cases, todo, track in plan if todo]
    if reverse:  # a second process working from the other end (with --others naming the first's CSV)
        plan = [(cases, todo[::-1], track) for cases, todo, track in plan[::-1]]
    prof = plateau_profile(SPEEDS_KMH, HOLD_S)
    config = DiagnoseConfig(sim_report_s=0.0)  # the report simulation draws figures only: not scored
    code = code_version()
    for whole, batch, track in plan:
        if others:  # skip what a process working from the other end has finished meanwhile
            finished = _done(others)
            batch = [c for c in batch if f"{c[0]}-{c[1]}" not in finished]
            if not batch:
                continue
        cases = [make_case(k, s, base, which=w) for k, s, w in whole]
        # one track per batch (batch_plan): every case of the batch gets the batch's level and slope
        for c in cases:
            c["truth"].track.update({"level": track["level"], "slope": track["slope"]})
        t0 = time.perf_counter()
        with blas_threads(1):
            recs = simulate_cases(cases, prof, track_seed=track["seed"])
        t_sim = time.perf_counter() - t0
        by_name = {c["truth"].case: (c, rec) for c, rec in zip(cases, recs)}
        for c, rec in (by_name[f"{k}-{s}"] for k, s, _ in batch):
            if others and c["truth"].case in _done(others):
                continue  # the process from the other end diagnosed it while this batch was simulated
            if save is not None:
                save.mkdir(parents=True, exist_ok=True)
                save_recording_npz(rec, save / f"{c['truth'].case}.npz")
            diag = run_case(rec, base, config)
            if keep is not None:
                keep_diagnosis(keep, c["truth"], diag)
            row = scored_row(c["truth"], diag)
            row["recording_sim_s"] = t_sim / len(cases)
            row["code"] = code
            pd.DataFrame([row]).reindex(columns=COLUMNS).to_csv(out, mode="a", header=not out.exists(), index=False)
            print(f"{row['case']:>16}  truth {row['truth']:<45} -> {row['outcome']:<15} {row['named']:<30} "
                  f"({row['confidence']}, {row['time_s']:.0f} s)", flush=True)
    return _read(out)


def markdown(tab: pd.DataFrame) -> str:
    """The score table as a Markdown table (as in the README)."""
    def cell(v):
        if isinstance(v, float):
            return "-" if not np.isfinite(v) else f"{v:.0f}" if abs(v) >= 10 else f"{v:.2f}"
        return str(v)

    lines = ["| " + " | ".join(tab.columns) + " |", "|" + "---|" * len(tab.columns)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in tab.itertuples(index=False)]
    return "\n".join(lines)


def by_mechanism(df: pd.DataFrame) -> pd.DataFrame:
    """Per hidden mechanism of the single-mechanism cases: cases, named right (of them with high or
    moderate confidence), and the outcomes otherwise."""
    g = df[df["kind"] == "mechanism"].copy()
    g["mech"] = g["truth"].astype(str).str.split(":").str[0]
    confident = g["confidence"].isin(["high", "moderate"])
    out = g.assign(confident_right=g["right"].astype(bool) & confident).groupby("mech").agg(
        cases=("case", "size"), right=("right", "sum"), confident_right=("confident_right", "sum"),
        nothing_missing=("outcome", lambda o: int((o == "nothing_missing").sum())),
        unexplained=("outcome", lambda o: int((o == "unexplained").sum())))
    return out.reset_index()


def names(df: pd.DataFrame) -> pd.DataFrame:
    """Every row where a mechanism was named, right or wrong."""
    named = df["named"].astype(str).replace({"nan": "", "-": ""}) != ""
    cols = ["case", "truth", "named", "confidence", "right", "wrong_name", "parameter_error", "misfit_ratio"]
    return df.loc[named, cols]


#: Where the hidden mechanism of a single-mechanism case drops out of the diagnosis (:func:`loss_stage`).
STAGES = ("named", "no candidate fit", "not simulated", "not scanned", "not refined", "beaten", "refused")


def loss_stage(truth_key: str, diag, scan_cap: int | None = None) -> tuple[str, str]:
    """``(stage, detail)``: how far the diagnosis ``diag`` carried the hidden mechanism ``truth_key``.

    Read from a stored diagnosis (``--keep``) alone: *named* (the verdict names it); *no candidate fit*
    (the spectral stage did not fit it: not plausible for the signature, or the baseline or re-tune fitted
    within noise); *not simulated* (the simulation stage did not run); *not scanned* (not among the
    candidates :func:`carsway.diagnose.refine._choose` takes, re-derived here from the stored spectral
    fits with today's ``MAX_SCANNED`` or, for older diagnoses, ``scan_cap``, ``--scan-cap``); *not
    refined* (scanned, but not among the best ``max_candidates`` of the scan); *beaten* (fitted by
    simulation, another candidate's BIC lower); *refused* (the best simulated single, but the verdict
    rules did not name it; the detail is the reason given).
    """
    from carsway.diagnose.refine import _choose

    v, dec = diag.verdict, diag.decision or {}
    if v.outcome == "mechanism" and truth_key in v.named:
        return "named", v.confidence
    if truth_key not in {c.key for c in diag.candidates}:
        return "no candidate fit", v.outcome
    base = dec.get("baseline")
    if base is None or getattr(base, "backend", None) != "simulation":
        return "not simulated", v.outcome
    scanned = _choose(list(diag.candidates), diag.config, [], dec.get("signature"), scan_cap)
    if truth_key not in {c.key for c in scanned}:
        return "not scanned", ""
    sims = {c.key: c for c in dec.get("candidates", ())}
    if truth_key not in sims:
        return "not refined", ""
    best = min(sims.values(), key=lambda c: c.bic)
    if best.key != truth_key:
        return "beaten", f"{best.key} by {sims[truth_key].bic - best.bic:.1f} in BIC"
    why = [r for r in v.reasons if not r.startswith(("best single", "runner-up", "spectral:"))]
    return "refused", why[0] if why else v.outcome


def losses(folder: Path, scan_cap: int | None = None) -> pd.DataFrame:
    """:func:`loss_stage` of every stored single-mechanism diagnosis of ``folder`` (``--keep``)."""
    rows = []
    for kept in _stored(folder):
        truth = kept["truth"]
        if truth.kind != "mechanism":
            continue
        stage, detail = loss_stage(truth.mechanisms[0], kept["diagnosis"], scan_cap)
        rows.append({"case": truth.case, "truth": truth.mechanisms[0], "stage": stage, "detail": detail})
    if not rows:
        raise SystemExit(f"twin_suite: no stored single-mechanism diagnosis (*.pkl.gz) in {folder}")
    return pd.DataFrame(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=104)
    ap.add_argument("--out", type=Path, default=Path("twin-results.csv"))
    ap.add_argument("--seed-base", type=int, default=1000,
                    help="the first case's seed (cases are named <kind>-<seed>); the verdict rules were set "
                         "looking at seeds 1000-1103 and a few near 2000, so a fresh base (5000) gives an untuned test")
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--table", action="store_true", help="print the table of an existing CSV only")
    ap.add_argument("--save", type=Path, help="also keep every recording as <case>.npz in this folder")
    ap.add_argument("--only", nargs="*",
                    help="run only these kinds, mechanisms or cases (e.g. null yaw_damper_unloading mechanism-8035)")
    ap.add_argument("--reverse", action="store_true", help="run the remaining cases from the last one backwards")
    ap.add_argument("--others", nargs="*", type=Path, default=[],
                    help="CSVs of other processes running the same suite: their cases are skipped")
    ap.add_argument("--keep", type=Path, help="also store every diagnosis' decision inputs as <case>.pkl.gz here")
    ap.add_argument("--rescore", type=Path, help="the table of the diagnoses stored with --keep in this folder, "
                    "their verdicts made again by the current rules (no simulation but rule 11's check of a "
                    "confident name stored without it)")
    ap.add_argument("--rows", type=Path, help="with --rescore: also write the rescored rows to this (new) CSV")
    ap.add_argument("--floor-db", type=float, help="with --rescore: re-evaluate the stored fits at this "
                    "model-form floor first (an approximation: the values stay those fitted at the run's floor)")
    ap.add_argument("--losses", type=Path, help="where the hidden mechanism of each stored single-mechanism "
                    "diagnosis (--keep folder) drops out: not fitted, not simulated, not scanned, not refined, "
                    "beaten by another candidate, refused by the verdict rules, or named")
    ap.add_argument("--scan-cap", type=int, help="with --losses: the cap on scanned vehicle-changing candidates "
                    "(refine.MAX_SCANNED) the stored diagnoses were made with (4 until stop 19)")
    ap.add_argument("--markdown", action="store_true", help="print the table as Markdown (for the README)")
    ap.add_argument("--code", nargs="*", help="with --table: only the rows of these code versions (the CSV's "
                    "code column)")
    a = ap.parse_args()
    if a.losses:
        lo = losses(a.losses, a.scan_cap)
        print(lo.to_string(index=False, max_colwidth=110))
        print("\nby mechanism and stage:")
        lo["truth"] = lo["truth"].str.split(":").str[0]
        stage = pd.Series(pd.Categorical(lo["stage"], STAGES), name="stage")
        print(pd.crosstab(lo["truth"], stage, dropna=False, margins=True, margins_name="all").to_string())
        return
    if a.rescore:
        df = rescore(a.rescore, a.floor_db)
        if a.rows is not None:
            if a.rows.exists():
                raise SystemExit(f"twin_suite: {a.rows} exists; give a new file for the rescored rows")
            df.to_csv(a.rows, index=False)
    elif a.table:
        df = read_rows([a.out, *a.others])
        if a.code:
            df = df[df["code"].astype(str).isin(a.code)]
    else:
        df = run(a.cases, a.out, a.resume, a.save, a.only, a.reverse, a.others, a.keep, a.seed_base)
    tab = score_table(df.to_dict("records"))
    print()
    print(markdown(tab) if a.markdown else tab.to_string(index=False, float_format=lambda x: f"{x:.2f}"))
    print("\nsingle mechanisms, by mechanism:")
    print(by_mechanism(df).to_string(index=False))
    print("\nevery name given:")
    print(names(df).to_string(index=False, float_format=lambda x: f"{x:.2f}"))
    print(f"\n{len(df)} cases; right = the hidden mechanism(s) named (mechanism/pair) or no mechanism named "
          "(null, parameter, outside); confident wrong name = a named mechanism that is not the truth with "
          "high or moderate confidence")


if __name__ == "__main__":
    main()
