"""Rule 11/12's second-track check of a stored twin diagnosis, with challengers of your choice.

    python benchmarks/challenge_stored.py KEEP_DIR/null-9013.pkl.gz primary.longitudinal_stiffness_npm

simulates (about a minute on two cores) the stored diagnosis' reference, its named structure and the
reference with each given file parameter at -2, -1, +1, +2 stated uncertainties
(:func:`carsway.diagnose.challenge.challenge`), and prints the chi^2 and BIC of every item.  The stored
diagnosis comes from ``benchmarks/twin_suite.py --keep DIR``.  Stop 21 used it to find why null-9013 was
named "conicity" (verdict.py, rule 12).
"""

from __future__ import annotations

import argparse
import gzip
import pickle
import sys
import time
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("stored", type=Path, help="a <case>.pkl.gz written by twin_suite.py --keep")
    ap.add_argument("parameters", nargs="+", help="dotted file parameters to challenge the name with")
    a = ap.parse_args()

    import carsway.diagnose.refine as refine
    from carsway.diagnose.challenge import challenge, challengers
    from carsway.diagnose.fit import model_parameters
    from carsway.diagnose.sensors import sensor_layout
    from carsway.diagnose.simbackend import SimulationPredictor
    from carsway.diagnose.twin import twin_baseline
    from carsway.diagnose.verdict import reference

    try:
        with gzip.open(a.stored, "rb") as fh:
            kept = pickle.load(fh)
    except (OSError, pickle.UnpicklingError, EOFError) as e:
        raise SystemExit(f"challenge_stored: {a.stored}: not a stored diagnosis ({e}); give a file of --keep")
    base = twin_baseline("original")
    diag = kept["diagnosis"]
    dec = diag.decision or {}
    if diag.verdict.best is None or dec.get("baseline") is None or dec["baseline"].backend != "simulation":
        raise SystemExit(f"challenge_stored: {a.stored}: no decision made by simulation to challenge")
    known = {d for d, _ in base.items()}
    unknown = [p for p in a.parameters if p not in known]
    if unknown:
        raise SystemExit(f"challenge_stored: unknown parameter(s) {', '.join(unknown)}")
    ref = reference(dec["baseline"], dec["retuned"])
    rec, cfg = diag.recording, diag.config
    mask = ref.residuals.valid & (diag.baseline.residuals.valid if diag.baseline is not None else True)
    sim = SimulationPredictor(base, sensor_layout(base, rec.channels, cfg.sensors), rec, cfg)
    seen = {}
    final_rows = refine._final_rows

    def keep_rows(*args):
        seen["rows"] = final_rows(*args)
        return seen["rows"]

    refine._final_rows = keep_rows          # challenge() imports it at call time: its rows are printed below
    t = time.perf_counter()
    ch = challenge(sim, rec, cfg, mask, base, ref, diag.verdict.best, a.parameters)
    print(f"{kept['truth'].case}: stored verdict {diag.verdict.outcome} {diag.verdict.best.key} "
          f"({diag.verdict.confidence}); second track (seed {ch['seed']}), {time.perf_counter() - t:.0f} s",
          file=sys.stderr)
    grid = challengers(base, ref, a.parameters)
    labels = ["reference", f"named {ch['named']}"] + [f"{d} {x:+g} u" for d, x, _, _ in grid]
    structures = [ref.structure, diag.verdict.best.structure] + [st for _, _, st, _ in grid]
    print(f"{'item':52s} {'chi2':>8s} {'cells':>6s} {'BIC':>8s}")
    for lab, st, row in zip(labels, structures, seen["rows"]):
        bic = row[2] + model_parameters(st, base, rec.channels) * np.log(max(row[3], 2))
        print(f"{lab:52s} {row[2]:8.1f} {row[3]:6d} {bic:8.1f}")
    print(f"gain {ch['gain']:.1f}, margin {ch['margin']:.1f} ({ch['parameter']} {ch['x']:+g} u; "
          f"within noise: {ch['challenger_within_noise']})")


if __name__ == "__main__":
    main()
