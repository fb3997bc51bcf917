"""Streaming helpers: block-wise anti-aliased decimation and record framing.

They let the analysis walk an 8-hour log block by block in bounded memory
and give the same numbers as a single pass over the whole log.
"""

from __future__ import annotations

import queue
import threading

import numpy as np

from carsway.signal.filters import kaiser_lowpass


class StreamDecimator:
    """Anti-aliased decimation by an integer factor, block by block, NaN-aware.

    A linear-phase FIR low-pass (:func:`carsway.signal.filters.kaiser_lowpass`: flat to 0.4 of
    the output rate, 60 dB from 0.6 of it), evaluated only at every ``q``-th sample (the last
    ``n_taps - 1`` input samples carried across blocks).  Its delay of ``(n_taps - 1) / 2``
    input samples is exact at every frequency and is removed from the output times
    (:attr:`delay_s`), so a decimated sample at index ``k`` belongs to time ``t0 + k / fs_out``.
    Before the first sample the input is taken as constant (no start transient).

    Gaps: ``NaN`` input is replaced by zero for filtering, and every output sample whose taps
    touch a ``NaN`` is ``NaN`` (365 taps = 0.36 s at 1 kHz to 50 Hz).

    Results do not depend on how the log is cut into blocks (the same products, state carried).

    Only the kept outputs are computed, in polyphase form: output ``k`` is
    ``sum_p sum_j x[(k + p) q + j] h_r[p q + j]`` for the reversed taps ``h_r`` cut into rows of
    ``q`` (Crochiere & Rabiner, Multirate Digital Signal Processing, 1983, sec. 3.3; Oppenheim &
    Schafer, Discrete-Time Signal Processing, 3rd ed., sec. 4.7.5), i.e. one matrix product per
    block.

    Parameters
    ----------
    fs_hz : float
        Input rate [Hz].
    target_fs_hz : float
        Wanted output rate [Hz]; the factor is ``q = max(1, floor(fs/target))``.
    """

    def __init__(self, fs_hz: float, target_fs_hz: float):
        self.fs_hz = float(fs_hz)
        self.q = max(1, int(np.floor(self.fs_hz / target_fs_hz + 1e-9)))
        self.fs_out_hz = self.fs_hz / self.q
        self._phase = 0  # index (mod q) of the next input sample
        if self.q > 1:
            self.taps = kaiser_lowpass(self.q)
            self.delay_samples = (len(self.taps) - 1) / 2.0
            # polyphase form: the reversed taps, zero-padded in front to P whole rows of q
            n_rows = -(-len(self.taps) // self.q)
            self._pad = n_rows * self.q - len(self.taps)
            padded = np.concatenate((np.zeros(self._pad), self.taps[::-1]))
            self._poly = np.ascontiguousarray(padded.reshape(n_rows, self.q).T)  # (q, P)
        else:
            self.taps = None
            self.delay_samples = 0.0
        self.delay_s = self.delay_samples / self.fs_hz
        self._hist = None  # last n_taps - 1 input samples (NaN as 0) and where they were NaN
        self._hist_bad = None

    def process(self, x: np.ndarray) -> np.ndarray:
        """Decimate the next block ``x``; returns the output samples it completes."""
        x = np.asarray(x, dtype=float)
        if self.q == 1:
            return x.copy()
        n_taps = len(self.taps)
        bad = ~np.isfinite(x)
        any_bad = bool(bad.any())
        xf = np.where(bad, 0.0, x) if any_bad else x
        if self._hist is None:
            self._hist = np.full(n_taps - 1, xf[0] if len(xf) else 0.0)
            self._hist_bad = np.zeros(n_taps - 1, dtype=bool)
        buf = np.concatenate((np.zeros(self._pad), self._hist, xf))
        start = (-self._phase) % self.q  # first sample of this block at a multiple of q
        n_out = max(0, (len(x) - start + self.q - 1) // self.q)
        # Output k is the dot product of the reversed taps with the n_taps samples ending at block
        # sample start + k q, i.e. with rows k .. k + P - 1 of the signal cut into rows of q: one
        # matrix product (rows x q) @ (q x P), then the sum of its P shifted columns.
        n_poly = self._poly.shape[1]
        rows = buf[start:start + (n_out + n_poly - 1) * self.q].reshape(-1, self.q)
        z = rows @ self._poly
        out = z[:n_out, 0].copy()
        for p in range(1, n_poly):
            out += z[p:p + n_out, p]
        if any_bad or self._hist_bad.any():
            bad_buf = np.concatenate((self._hist_bad, bad))
            count = np.concatenate(([0], np.cumsum(bad_buf, dtype=np.int64)))
            first = start + self.q * np.arange(n_out)
            out[count[first + n_taps] - count[first] > 0] = np.nan
            self._hist_bad = bad_buf[len(bad_buf) - (n_taps - 1):].copy()
        self._hist = buf[len(buf) - (n_taps - 1):].copy()  # a copy: keeps no full-rate block alive
        self._phase = (self._phase + len(x)) % self.q
        return out


class RecordFramer:
    """Cut consecutive blocks into whole records of ``n`` samples, carrying the remainder."""

    def __init__(self, n: int):
        self.n = int(n)
        self._carry: dict[str, np.ndarray] = {}
        self.records_done = 0

    def push(self, channels: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Add a block; return ``{name: records_2d}`` of the records it completes."""
        out = {}
        n_rec = None
        for name, x in channels.items():
            buf = np.concatenate([self._carry[name], x]) if name in self._carry else np.asarray(x, float)
            k = len(buf) // self.n
            n_rec = k if n_rec is None else min(n_rec, k)
            self._carry[name] = buf
        for name, buf in self._carry.items():
            out[name] = buf[: n_rec * self.n].reshape(n_rec, self.n)
            self._carry[name] = buf[n_rec * self.n :]
        self.records_done += n_rec or 0
        return out

    @property
    def leftover_samples(self) -> int:
        return len(next(iter(self._carry.values()))) if self._carry else 0


class _Failed:
    def __init__(self, exc: BaseException):
        self.exc = exc


def prefetch(iterable, depth: int = 1):
    """Iterate ``iterable`` in a background thread, ``depth`` items ahead.

    Reading the next block (pyarrow decoding, which releases the GIL) then
    overlaps with analysing the current one.  An exception in the reader is
    re-raised in the caller at the point it occurred.
    """
    q: queue.Queue = queue.Queue(maxsize=depth)
    done = object()
    stop = threading.Event()

    def put(item) -> bool:
        while not stop.is_set():
            try:
                q.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def worker():
        try:
            for item in iterable:
                if not put(item):
                    return
        except BaseException as exc:  # handed to the consumer, raised there
            put(_Failed(exc))
        put(done)

    thread = threading.Thread(target=worker, name="carsway-prefetch", daemon=True)
    thread.start()
    try:
        while True:
            item = q.get()
            if item is done:
                return
            if isinstance(item, _Failed):
                raise item.exc
            yield item
    finally:
        stop.set()
