"""Secondary lateral bump-stop (or flange) contact: stiffening above a gap.

Notes §11 #5.  ``F = k (|y| - g)_+ sgn(y)`` on the carbody-bogie lateral
displacement: the carbody 0.5-2 Hz response and impacts at large swaying;
the backbone frequency rises with amplitude, peaks are clipped (kurtosis
above 3).  Statistically linearised as ``k erfc(g / (sqrt 2 sigma))``.

Parameters: ``gap_m`` and ``stiffness_npm`` of the stop.
"""

from __future__ import annotations

from carsway.diagnose.catalogue.base import Mechanism, ParamSpec, pm, score


#: The smallest gap a vehicle file may carry (BumpStopParams.gap_m's plausible range).
GAP_MIN_M = 0.005


class BumpStop(Mechanism):
    key = "bump_stop"
    title = "lateral bump-stop contact"
    notes = "notes §11 #5"
    signature = "carbody 0.5-2 Hz stiffening at large swaying: frequency rises with amplitude, clipped peaks"
    parameters = (
        # the lower bound is the parameter file's plausible minimum (carsway.model.params.BumpStopParams):
        # below it the simulated vehicle cannot carry the stop, and until stop 18 a fit that went there
        # (mechanism-8076 of the sixth twin-suite run: 4.6 mm) was silently scored as the baseline
        ParamSpec("gap_m", "m", GAP_MIN_M, 0.06, 0.01, True, "free lateral clearance"),
        ParamSpec("stiffness_npm", "N/m", 1e5, 2e7, 1e6, True, "stop stiffness"),
    )

    def start(self, params):
        return {"gap_m": min(0.06, max(GAP_MIN_M, 0.4 * params.bump_stop.gap_m)),
                "stiffness_npm": params.bump_stop.stiffness_npm}

    def plausibility(self, sig):
        return score(("carbody" in sig.get("bodies", []), 0.15), (sig.get("amplitude") in ("grows", "shrinks"), 0.2),
                     (sig.get("low_band", False), 0.1))

    def spectral(self, spec, theta):
        return spec.with_changes(bump_gap_m=float(theta["gap_m"]), bump_stiffness_npm=float(theta["stiffness_npm"]))

    def vehicle(self, params, theta):
        gap = float(theta["gap_m"])
        if gap < GAP_MIN_M:
            return None   # below the parameter file's plausible range (outside the fit's bounds)
        return params.replace(_note="carsway diagnose: fitted lateral bump stop",
                              **{"bump_stop.gap_m": gap, "bump_stop.stiffness_npm": float(theta["stiffness_npm"])})

    def describe(self, theta, sd=None, params=None):
        sd = sd or {}
        return (f"lateral bump stop engages at {pm(theta['gap_m'], sd.get('gap_m'), 1e3)} mm with "
                f"{pm(theta['stiffness_npm'], sd.get('stiffness_npm'), 1e-6)} MN/m")
