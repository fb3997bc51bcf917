"""Accelerometer effects on one channel: gravity projected by roll, position offset, tilt.

Notes §11 #8a-8c.  A floor sensor reads ``y'' + h phi'' - g phi`` (sign per
convention, 8a), one off the bogie centre picks up yaw ``x_s psi''`` (8b), a
tilted one mixes in vertical motion (8c).  Signature: a residual in that
channel only (notes §10.3 last row), fading above ~3 Hz for the gravity term.

One candidate per lateral channel.  Parameters: ``dz_m`` and ``dx_m`` (the
sensor's offset from the assumed point) and ``gravity_gain`` (0: a
kinematic acceleration, 1: the specific force of a body-fixed sensor).  Tilt
mixes in vertical accelerations, which the lateral diagnosis model does not
have; it is not fitted (docs/diagnose.md).
"""

from __future__ import annotations


from carsway.channels import parse_channel
from carsway.diagnose.catalogue.base import Mechanism, ParamSpec, score
from carsway.model.params import STANDARD_GRAVITY_MPS2


class Accelerometer(Mechanism):
    notes = "notes §11 #8a-8c"
    parameters = (
        ParamSpec("dz_m", "m", -1.5, 1.5, 0.0, False, "height offset of the sensor"),
        ParamSpec("dx_m", "m", -6.0, 6.0, 0.0, False, "longitudinal offset of the sensor"),
        ParamSpec("gravity_gain", "1", 0.0, 1.3, 1.0, False, "gravity component of the body roll sensed"),
    )

    def __init__(self, channel: str):
        self.channel = channel
        self.key = f"accelerometer:{channel}"
        self.title = f"accelerometer effect on {channel} (position, gravity projection)"
        self.signature = f"a residual in {channel} only; the other channels agree"

    def start(self, params, gravity: float = 1.0):
        return {"dz_m": 0.0, "dx_m": 0.0, "gravity_gain": gravity}

    def plausibility(self, sig):
        return score((sig.get("channel_specific") == self.channel, 0.7), (sig.get("low_band", False), 0.05),
                     base=0.05)

    def spectral(self, spec, theta):
        sens = []
        for s in spec.sensors:
            if s.channel == self.channel:
                x, y, z = s.point_m
                s = s.__class__(**{**s.__dict__, "point_m": (x + float(theta["dx_m"]), y, z + float(theta["dz_m"])),
                                   "gravity_gain": float(theta["gravity_gain"])})
            sens.append(s)
        return spec.with_changes(sensors=tuple(sens))

    def post(self, channels, fs_hz, states, theta, sensors):
        """Linear combination of the basis sensors the simulation recorded (see simbackend)."""
        out = dict(channels)
        c = self.channel
        base = channels.get(c)
        dx = channels.get(f"{c}@dx")
        dz = channels.get(f"{c}@dz")
        if base is None or dx is None or dz is None:
            return out
        g = states.get(f"{c}@roll")
        a = base + float(theta["dx_m"]) * (dx - base) + float(theta["dz_m"]) * (dz - base)
        if g is not None:
            a = a + (float(theta["gravity_gain"]) - states.get(f"{c}@gravity", 1.0)) * STANDARD_GRAVITY_MPS2 * g
        out[c] = a
        return out

    def describe(self, theta, sd=None, params=None):
        parts = []
        if abs(theta["dz_m"]) > 0.05:
            parts.append(f"{abs(theta['dz_m']):.2g} m {'above' if theta['dz_m'] > 0 else 'below'} the assumed point")
        if abs(theta["dx_m"]) > 0.1:
            parts.append(f"{abs(theta['dx_m']):.2g} m {'ahead of' if theta['dx_m'] > 0 else 'behind'} it")
        parts.append(f"gravity projection {theta['gravity_gain']:.2g} x g phi")
        return f"{self.channel}: sensor " + ", ".join(parts)


def accelerometer_candidates(channels) -> list[Accelerometer]:
    return [Accelerometer(c) for c in channels if parse_channel(c).axis == "y"]
