"""Settings of one diagnosis (what ``carsway diagnose`` options map to)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from carsway.errors import ParameterError

#: The scan of the simulation stage runs segments of this fraction of ``sim_design_s`` (it only has to
#: find the valley; carsway.diagnose.refine).
SCAN_FRACTION = 0.7


@dataclass(frozen=True)
class DiagnoseConfig:
    """Settings of :func:`carsway.diagnose.diagnose`.

    Parameters
    ----------
    speed_bin_kmh : float
        Width of the speed bins [km/h] (notes §10.1: 10-20 km/h).
    min_speed_kmh : float
        Windows below this speed are not used (stations, curves, creep model near standstill).
    max_speed_spread : float
        A window is used only if its speed range is at most this fraction of its mean speed
        ("near-constant-speed stretches only", notes §10.1).
    fs_hz : float
        Rate [Hz] the channels are decimated to (notes §10.1: 20-40 Hz for the carbody band;
        50 Hz keeps 0.3-20 Hz).
    segment_s : float
        Welch segment length [s] (frequency resolution 1/segment_s); 50 % overlap, Hann window.
    min_segments : int
        Fewest Welch segments a speed bin needs to be diagnosed.
    band_hz : (float, float)
        Frequency range of the residual map [Hz].
    bands_per_octave : int
        Resolution of the residual map's frequency bands.
    sway_band_hz : (float, float)
        Carbody swaying band [Hz] (dominant frequency, amplitude classes).
    amplitude_classes : int
        Amplitude classes per speed bin (segments split by their swaying-band rms); 1 disables.
    significance : float
        |z| threshold of a significant residual cell.
    floor_db : float
        Model-form tolerance [dB] added in quadrature to the estimation noise: differences
        below it are never reported (the spectral model and the time simulation agree to
        about this, docs/diagnose.md).
    track_spectrum : str
        Track irregularity spectrum the model assumes (carsway.model.track.SPECTRA).
    backend : {"auto", "simulation", "spectral"}
        Model used for the before/after comparison and the final fit: the nonlinear time
        simulation (carsway.model.simulation) or the statistically linearised spectral model.
    sim_segment_s : float
        Simulated time per speed bin [s] of the before/after models (of which ``sim_settle_s`` is
        discarded).  Near an instability the response is intermittent: 40 s segments of two track
        realisations were measured to differ by up to 12 dB in a band, 120 s by 3 dB (docs/diagnose.md).
    sim_design_s : float
        Simulated time per speed bin of the refinement variants [s] (they share one track realisation,
        so their differences are less noisy than their levels).
    sim_settle_s : float
    sim_report_s : float
        Simulated time per speed bin [s] of the before/after models drawn in the report and compared
        by Sperling index (0: the finals' own ``sim_segment_s``).  One finals' dwell is short for a
        Sperling index: on the README sample the after-model's carbody Sperling at 185 km/h read
        1.36-1.52 over two track realisations of 100 s, 1.57-1.59 of 600 s, against the recording's 1.58.
    seed : int
        Seed of the simulated track irregularities (common to all variants).
    max_candidates : int
        Candidates refined by simulation.
    fit_pairs : bool
        Also fit pairs of the best single candidates.
    sensors : dict
        Sensor positions overriding the defaults (carsway.diagnose.sensors).
    sensor_gravity : bool
        The accelerometers measure the gravity component of their body's roll (as the
        simulation's accelerometers do).
    """

    speed_bin_kmh: float = 20.0
    min_speed_kmh: float = 40.0
    max_speed_spread: float = 0.08
    fs_hz: float = 50.0
    segment_s: float = 20.0
    min_segments: int = 6
    band_hz: tuple = (0.3, 15.0)
    bands_per_octave: int = 3
    sway_band_hz: tuple = (0.5, 3.0)
    amplitude_classes: int = 3
    significance: float = 3.0
    floor_db: float = 1.0
    track_spectrum: str = "tbt3352"
    backend: str = "auto"
    sim_segment_s: float = 100.0
    sim_design_s: float = 60.0
    sim_settle_s: float = 10.0
    sim_report_s: float = 400.0
    seed: int = 0
    max_candidates: int = 2
    fit_pairs: bool = True
    sensors: dict = field(default_factory=dict)
    sensor_gravity: bool = True

    def __post_init__(self):
        if not self.speed_bin_kmh > 0:
            raise ParameterError(f"speed bin width must be positive, got {self.speed_bin_kmh} km/h")
        lo, hi = self.band_hz
        if not 0 < lo < hi < 0.45 * self.fs_hz:
            raise ParameterError(
                f"diagnosis band {self.band_hz} Hz must satisfy 0 < low < high < 0.45 x {self.fs_hz:g} Hz")
        if self.segment_s * lo < 2.0:
            raise ParameterError(
                f"segment of {self.segment_s:g} s resolves {1 / self.segment_s:.3g} Hz; the band starts at "
                f"{lo:g} Hz - use a longer segment or a higher lower band edge")
        if self.backend not in ("auto", "simulation", "spectral"):
            raise ParameterError(f"backend {self.backend!r} must be 'auto', 'simulation' or 'spectral'")
        if self.min_segments < 2:
            raise ParameterError("min_segments must be at least 2")
        if self.sim_settle_s >= min(self.sim_segment_s, self.sim_design_s):
            raise ParameterError("sim_settle_s must be shorter than sim_segment_s")
        # a simulated segment must leave two half-overlapping Welch segments after its settling (the
        # simulation's min_segments, simbackend), or it has no spectrum at all
        need = self.sim_settle_s + 1.5 * self.segment_s
        for name, length in (("sim_segment_s", self.sim_segment_s),
                             (f"{SCAN_FRACTION:g} x sim_design_s (the scan)", SCAN_FRACTION * self.sim_design_s)):
            if length < need:
                raise ParameterError(f"{name} is {length:g} s: a simulated segment needs at least sim_settle_s + 1.5 x "
                                     f"segment_s = {need:g} s (two Welch segments after the settling)")
        if self.sim_report_s != 0 and not self.sim_report_s > self.sim_settle_s:
            raise ParameterError(f"sim_report_s (--overlay-seconds) must be 0 (the finals' simulation) or longer than sim_settle_s "
                                 f"({self.sim_settle_s:g} s), got {self.sim_report_s:g}")

    @property
    def band_edges_hz(self) -> np.ndarray:
        """Edges of the residual-map bands (log-spaced, ``bands_per_octave`` per octave)."""
        lo, hi = self.band_hz
        n = max(1, int(round(np.log2(hi / lo) * self.bands_per_octave)))
        return np.geomspace(lo, hi, n + 1)

    def to_dict(self) -> dict:
        return asdict(self)
