"""Fixed-step exponential integrator (ETD Adams-Bashforth 2) for the nonlinear vehicle model.

For ``x' = A_r x + b_r + N(x, t)`` (:mod:`carsway.model.nonlinear`) one step is::

    x_{n+1} = e^{A h} x_n + h phi1(A h) (N_n + b_r) + h phi2(A h) (N_n - N_{n-1})

with ``phi1(z) = (e^z - 1)/z`` and ``phi2(z) = (e^z - 1 - z)/z^2`` - the
exponential Adams-Bashforth method of order 2 (Cox & Matthews, J. Comput.
Phys. 176 (2002) 430-455; Hochbruck & Ostermann, Acta Numerica 19 (2010)
209-286).  The stiff linear part - creep damping, primary springs, series
stiffness of the dampers, the fast relaxation of an unloaded damper - is
integrated exactly, so the step is set by the nonlinear remainder and the
output rate, not by the stiffest element.  ``e^{Ah}``, ``phi1`` and
``phi2`` come from one matrix exponential of the block matrix
``[[A h, I, 0], [0, 0, I], [0, 0, 0]]`` (Higham, Functions of Matrices, 2008,
§10.7) and are cached per damper regime and reference speed.

Every few steps the state is checked for finite values and for a wheelset
leaving the track; either stops the run with a
:class:`~carsway.errors.ConvergenceError` naming the time, speed and state.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from carsway.errors import ConvergenceError

#: Wheelset lateral displacement relative to the track [m] beyond which the model is invalid.
WHEELSET_LIMIT_M = 0.05


def etd_matrices(a: np.ndarray, h: float) -> np.ndarray:
    """``[e^{Ah} | h phi1(Ah) | h phi2(Ah)]`` as one (N, 3N) matrix."""
    n = a.shape[0]
    z = np.zeros((3 * n, 3 * n))
    z[:n, :n] = a * h
    z[:n, n:2 * n] = np.eye(n)
    z[n:2 * n, 2 * n:] = np.eye(n)
    e = expm(z)
    return np.hstack([e[:n, :n], h * e[:n, n:2 * n], h * e[:n, 2 * n:]])


class RegimeCache:
    """ETD matrices and ``A_r`` per (batch member, reference speed, damper regime)."""

    def __init__(self, model, h: float):
        self.model = model
        self.h = h
        self._store: list[dict] = [dict() for _ in range(len(model.params))]
        self.computed = 0

    def get(self, member: int, speed_ref: float, unloaded: np.ndarray):
        key = (speed_ref, unloaded.tobytes())
        hit = self._store[member].get(key)
        if hit is None:
            a = self.model.regime_matrix(member, speed_ref, unloaded)
            hit = (etd_matrices(a, self.h), a)
            self._store[member][key] = hit
            self.computed += 1
        return hit


def integrate(model, x0: np.ndarray, h: float, n_steps: int, speed: np.ndarray, inputs, out_every: int,
              on_output, speed_ref_tol: float = 0.02, check_every: int = 8, labels=None, t0: float = 0.0,
              input_arrays: dict | None = None):
    """Run ``n_steps`` ETD-AB2 steps of size ``h`` from ``x0`` (B, n_state).

    Parameters
    ----------
    speed : ndarray (B, n_steps + 1)
        Speed at every step [m/s].
    inputs : callable
        ``inputs(k) -> dict`` of remainder inputs at step ``k`` (see
        :meth:`NonlinearModel.remainder`).
    out_every : int
        Call ``on_output(k, x, xdot)`` every ``out_every`` steps (and at k = 0).
    speed_ref_tol : float
        Relative speed change after which the linear part is rebuilt for the
        new speed (the remainder always uses the actual speed).
    labels : sequence of str, optional
        Names of the batch members for error messages.
    input_arrays : dict, optional
        The inputs as arrays (B, ..., n_steps + 1); with them a single vehicle
        runs on the :class:`~carsway.model.fast_kernel.FastKernel` path.

    Returns
    -------
    ndarray
        Final state (B, n_state).

    Raises
    ------
    ConvergenceError
        Non-finite state or a wheelset more than 50 mm off the track centre.
    """
    from carsway.model.fast_kernel import FastKernel

    if input_arrays is not None and FastKernel.applicable(model):
        return _integrate_single(model, x0, h, n_steps, speed, input_arrays, out_every, on_output,
                                 speed_ref_tol, check_every, labels, t0)
    bsz = x0.shape[0]
    n, ns = model.n, model.n_state
    cache = RegimeCache(model, h)
    x = np.array(x0, dtype=float)
    vref = speed[:, 0].copy()
    varying = bool(np.any(speed != speed[:, :1]))
    have_prev = False
    big = np.zeros((bsz, 3 * ns))
    nbuf = np.empty((bsz, ns))
    prev = np.zeros((bsz, ns))
    # The members' current ETD matrices stacked, so that a step is one batched matrix-vector product
    # (numpy's matmul makes it one gemv per member, the same as ``g @ big[b]``: the numbers are
    # unchanged); a member's slice is replaced only when its damper regime or reference speed changes.
    g_all = np.empty((bsz, ns, 3 * ns))
    a_all = np.empty((bsz, ns, ns))
    held = np.zeros((bsz, model.m), bool)
    stale = np.ones(bsz, bool)
    for k in range(n_steps + 1):
        v = speed[:, k]
        if varying:
            changed = np.abs(v / vref - 1.0) > speed_ref_tol
            if changed.any():
                vref = np.where(changed, v, vref)
                stale |= changed
                have_prev = False  # first-order step after a change of the linear part
        inp = inputs(k)
        unloaded, offset = model.regimes(x)
        rem = model.remainder(x, v, vref, inp, out=nbuf)
        big[:, :ns] = x
        big[:, ns:2 * ns] = rem
        big[:, ns + 2 * n:2 * ns] += offset
        if have_prev:
            np.subtract(rem, prev, out=big[:, 2 * ns:])
        else:
            big[:, 2 * ns:] = 0.0
        stale |= (unloaded != held).any(axis=1)
        if stale.any():
            for b in np.flatnonzero(stale):
                g_all[b], a_all[b] = cache.get(b, float(vref[b]), unloaded[b])
            held[:] = unloaded
            stale[:] = False
        if k % out_every == 0:
            xdot = np.matmul(a_all, x[:, :, None])[:, :, 0] + big[:, ns:2 * ns]
            on_output(k, x, xdot)
        if k % check_every == 0:
            _check(model, x, k * h + t0, v, inp, labels)
        if k == n_steps:
            break
        prev[:] = rem
        have_prev = True
        x = np.matmul(g_all, big[:, :, None])[:, :, 0]
    return x


def _integrate_single(model, x0, h, n_steps, speed, arrays, out_every, on_output, speed_ref_tol, check_every,
                      labels, t0):
    """The same ETD-AB2 loop for one vehicle on 1-D arrays with the fast remainder kernel."""
    from carsway.model.fast_kernel import FastKernel

    kern = FastKernel(model)
    n, ns = model.n, model.n_state
    cache = RegimeCache(model, h)
    x = np.array(x0[0], dtype=float)
    v_arr = speed[0]
    vref = float(v_arr[0])
    varying = bool(np.any(v_arr != v_arr[0]))
    yt = np.ascontiguousarray(arrays["y_track"][0].T)
    roll = np.ascontiguousarray(arrays["roll_track"][0].T)
    rr = np.ascontiguousarray(arrays["roll_rate_track"][0].T)
    pres = np.ascontiguousarray(arrays["prescribed_accel"][0].T)
    big = np.zeros(3 * ns)
    prev = np.zeros(ns)
    have_prev = False
    for k in range(n_steps + 1):
        v = float(v_arr[k])
        if varying and abs(v / vref - 1.0) > speed_ref_tol:
            vref = v
            have_prev = False
        rem, unloaded, offset = kern.evaluate(x, v, vref, yt[k], roll[k], rr[k], pres[k])
        g, a = cache.get(0, vref, unloaded)
        big[:ns] = x
        big[ns:2 * ns] = rem
        big[ns + 2 * n:2 * ns] += offset
        if have_prev:
            np.subtract(rem, prev, out=big[2 * ns:])
        else:
            big[2 * ns:] = 0.0
        if k % out_every == 0:
            on_output(k, x[None], (a @ x + big[ns:2 * ns])[None])
        if k % check_every == 0:
            _check(model, x[None], k * h + t0, np.array([v]), {"y_track": yt[k][None]}, labels)
        if k == n_steps:
            break
        prev[:] = rem
        have_prev = True
        x = g @ big
    return x[None]


def _check(model, x, t, v, inp, labels):
    if not np.all(np.isfinite(x)):
        b, i = np.argwhere(~np.isfinite(x))[0]
        raise ConvergenceError(
            f"time simulation diverged at t = {t:.3f} s{_who(labels, b)} (speed {v[b]:.1f} m/s): "
            f"state {_state_name(model, i)} is {x[b, i]!r}; reduce dt_s or check the parameters"
        )
    y_rel = x[:, model.iy] - inp["y_track"]
    if np.any(np.abs(y_rel) > WHEELSET_LIMIT_M):
        b, j = np.argwhere(np.abs(y_rel) > WHEELSET_LIMIT_M)[0]
        raise ConvergenceError(
            f"wheelset {j + 1} left the track at t = {t:.3f} s{_who(labels, b)} (speed {v[b]:.1f} m/s): "
            f"lateral displacement {y_rel[b, j] * 1e3:.1f} mm exceeds {WHEELSET_LIMIT_M * 1e3:.0f} mm "
            "(derailment; the contact model is not valid there)"
        )


def _who(labels, b):
    return f" for {labels[b]}" if labels is not None else ""


def _state_name(model, i):
    n = model.n
    if i < n:
        return model.dof_names[i]
    if i < 2 * n:
        return model.dof_names[i - n] + " velocity"
    return model.maxwell_names[i - 2 * n] + " piston"
