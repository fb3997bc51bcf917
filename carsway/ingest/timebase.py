"""Time columns and the uniform sample grid, honestly.

Two steps every reader shares:

* :func:`parse_time` turns a time column (seconds from start, epoch s/ms/us/ns,
  ISO 8601 strings, datetime64) into float seconds plus the UTC time of zero.
* :func:`uniformize` checks the time stamps (backwards, duplicated, clock
  jumps, gaps), finds the effective sample rate from the **median** time step
  (never the mean of the time index, which gaps corrupt), and returns channels
  on a uniform grid with ``NaN`` in the gaps, plus :class:`QualityFinding` s
  for everything questionable (gaps, sample-and-hold rows, NaN cells,
  clipping, a low sample rate).

Resampling method (documented here once):

* Time stamps on a regular lattice (every stamp within 0.2 sample of
  ``t0 + k/fs``, possibly with whole samples missing) are **not resampled**:
  the samples are copied to their grid positions exactly; missing positions
  are ``NaN``.
* Irregular stamps are linearly interpolated onto a uniform grid at the
  effective rate ``1 / median(dt)`` (rounded to a whole Hz when within 0.5 %).
  Linear interpolation is itself a low-pass (response ``sinc^2(f/fs)``), so at
  the log's own rate it adds no aliasing beyond what the irregular sampling
  already holds.
* When a lower rate is requested (``ReadOptions.fs_hz``), the samples are
  first put on the effective-rate grid as above, then each gap-free segment is
  low-passed with an 8th-order zero-phase Butterworth filter at 0.8 times the
  new Nyquist frequency (``scipy.signal.sosfiltfilt``) and interpolated onto
  the new grid: an anti-aliased decimation that never smears across a gap.
* A grid point whose neighbouring samples are more than ``GAP_FACTOR`` median
  steps apart lies in a gap and is ``NaN``.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
import pandas as pd

from carsway.errors import DataQualityWarning, IngestError
from carsway.recording import QualityFinding

#: A time step larger than this many median steps is a gap.
GAP_FACTOR = 5.0
#: Largest residual [samples] from the lattice t0 + k/fs still taken as uniform sampling.
LATTICE_TOLERANCE = 0.2
#: Below this rate [Hz] the Sperling band (0.5-40 Hz, GB/T 5599-2019) cannot be covered.
SPERLING_MIN_FS_HZ = 80.0
#: Share of rows repeating the previous row exactly above which sample-and-hold is reported.
HOLD_SHARE = 0.10
#: At most this many individual gap findings per log (the rest are summarised).
MAX_GAP_FINDINGS = 50
#: Refuse to build a grid more than this many samples longer than the data (a clock jump).
MAX_GRID_GROWTH = 4

Place = Callable[[int], str]


def _row_place(i: int) -> str:
    return f"row {i + 1}"


def _where(source: str) -> str:
    return f"{source}: " if source else ""


def _warn(msg: str) -> None:
    warnings.warn(msg, DataQualityWarning, stacklevel=3)


@dataclass(frozen=True)
class TimeAxis:
    """A parsed time column.

    ``time_s`` holds seconds relative to ``zero``; ``start_time_utc`` is the
    UTC time of ``time_s == 0`` (None for relative time).
    """

    time_s: np.ndarray
    start_time_utc: pd.Timestamp | None
    findings: tuple = ()
    note: str = ""
    #: For block-wise readers: seconds = (raw - raw0) * scale_s for later batches
    #: of the same column (datetime64 columns: raw = int64 nanoseconds).
    raw0: float | int | None = None
    scale_s: float | None = None

    def convert(self, raw) -> np.ndarray:
        """Seconds (on this axis) of further raw values of the same column."""
        if self.raw0 is None:
            raise IngestError("this time column (text time stamps) cannot be read block-wise")
        a = np.asarray(raw)
        if a.dtype.kind == "M":
            a = a.astype("datetime64[ns]").view("int64")
        if a.dtype.kind in "iu":
            return (a.astype(np.int64) - np.int64(self.raw0)).astype(float) * self.scale_s
        return (a.astype(float) - float(self.raw0)) * self.scale_s


_UNIT_NS = {"s": 1_000_000_000, "ms": 1_000_000, "us": 1_000, "ns": 1}
#: Epoch values are taken as absolute time only if they fall in these years.
_EPOCH_YEARS = (1995, 2100)
_TZ_RE = re.compile(r"(Z|[+-]\d\d(:?\d\d)?)$")


def _epoch_plausible(first_ns: float) -> bool:
    lo = pd.Timestamp(f"{_EPOCH_YEARS[0]}-01-01").value
    hi = pd.Timestamp(f"{_EPOCH_YEARS[1]}-01-01").value
    return lo <= first_ns <= hi


def _median_step(v: np.ndarray) -> float:
    d = np.diff(v[: 200_001].astype(float))
    d = d[d > 0]
    return float(np.median(d)) if d.size else np.nan


def parse_time(values, unit: str = "auto", source: str = "", column: str = "time",
               place: Place = _row_place) -> TimeAxis:
    """Parse a time column into seconds and the UTC time of zero.

    Parameters
    ----------
    values : array-like
        Numbers, ISO 8601 strings or datetime64 values.
    unit : {"auto", "s", "ms", "us", "ns", "iso"}
        Declared unit of numeric time.  Numbers whose date would fall in
        1995-2100 in that unit are epoch time (absolute); others are time from
        an arbitrary start.  ``auto`` picks the unit by magnitude: the one that
        makes the first value a 1995-2100 date and the median step a plausible
        sample interval (10 us - 20 s); failing that, seconds from start (with
        a warning).
    source, column : str
        For messages.
    place : callable(int) -> str
        Describes row ``i`` in messages (``"line 12"``).

    Returns
    -------
    TimeAxis
        ``time_s`` relative to the first value.

    Raises
    ------
    IngestError
        Unparseable or empty time values, naming the first bad row.

    Notes
    -----
    pandas 3 infers a datetime resolution from the input (often ``M8[us]``),
    so integers taken from a datetime column can be 1000x off.  Epoch numbers
    are therefore converted with an explicit unit and kept as int64
    nanoseconds, and datetimes are cast with ``as_unit("ns")`` before any
    integer view.
    """
    where = _where(source)
    arr = np.asarray(values)
    if arr.size == 0:
        raise IngestError(f"{where}no rows of data")
    findings = []
    if arr.dtype.kind == "M":
        ns = (arr if arr.dtype == np.dtype("datetime64[ns]") else arr.astype("datetime64[ns]")).view("int64")
        ax = _from_ns(ns, True, "datetime64 time stamps (UTC)", findings, where, column, place)
        return replace(ax, raw0=int(ns[0]), scale_s=1e-9)
    if arr.dtype.kind in "OUS" and unit != "iso":
        num = pd.to_numeric(pd.Series(arr), errors="coerce").to_numpy()
        if np.isfinite(num).all():
            arr = num
    if arr.dtype.kind in "OUS" or unit == "iso":
        return _parse_iso(arr, where, column, place)
    if arr.dtype.kind == "b":
        raise IngestError(f"{where}time column {column!r} holds booleans, not times")
    if arr.dtype.kind == "f" and not np.isfinite(arr.sum()):
        i = int(np.argmax(~np.isfinite(arr)))
        raise IngestError(f"{where}{place(i)}: time ({column}) is empty or not a number; "
                          f"every row needs a time")
    first = float(arr[0])
    step = _median_step(arr)
    chosen = None
    if unit in _UNIT_NS:
        chosen = unit
        absolute = _epoch_plausible(first * _UNIT_NS[unit])
        note = f"{'epoch' if absolute else 'relative'} time in {unit} (declared)"
    else:
        absolute = False
        for u in ("ns", "us", "ms", "s"):
            dt_s = step * _UNIT_NS[u] / 1e9
            plausible_step = not np.isfinite(dt_s) or 1e-5 <= dt_s <= 20.0
            if _epoch_plausible(first * _UNIT_NS[u]) and plausible_step:
                chosen, absolute = u, True
                note = f"epoch time in {u} (decided from the magnitude {first:.6g})"
                break
        if chosen is None:
            for u in ("s", "ms", "us", "ns"):
                dt_s = step * _UNIT_NS[u] / 1e9
                if np.isfinite(dt_s) and 1e-5 <= dt_s <= 20.0:
                    chosen = u
                    break
            chosen = chosen or "s"
            note = f"time from start in {chosen} (assumed: no unit declared)"
            dt_s = step * _UNIT_NS[chosen] / 1e9
            msg = (f"{where}time column {column!r} has no unit; taken as {'seconds' if chosen == 's' else chosen} "
                   f"from start (median step {dt_s:.6g} s, i.e. {1 / dt_s if dt_s else float('nan'):.4g} Hz); "
                   f"declare the time unit if that is wrong")
            _warn(msg)
            findings.append(QualityFinding("units_assumed", msg, severity="warning"))
    scale = _UNIT_NS[chosen]
    if arr.dtype.kind in "iu":
        ns = arr.astype(np.int64) * scale
    else:
        ns = None
    if absolute:
        if ns is None:
            # float epoch: split into whole and fraction to keep sub-microsecond precision
            whole = np.floor(arr.astype(float))
            ns = whole.astype(np.int64) * scale + np.rint((arr - whole) * scale).astype(np.int64)
        ax = _from_ns(ns, True, note, findings, where, column, place)
        return replace(ax, raw0=arr[0].item(), scale_s=scale / 1e9)
    if ns is not None:
        t = (ns - ns[0]).astype(float) / 1e9
    else:
        t = (arr.astype(float) - first) * (scale / 1e9)
    return TimeAxis(t, None, tuple(findings), note, raw0=arr[0].item(), scale_s=scale / 1e9)


def _from_ns(ns, absolute, note, findings, where, column, place) -> TimeAxis:
    if ns.size and ns[0] == np.iinfo(np.int64).min:
        raise IngestError(f"{where}{place(0)}: time ({column}) is missing (NaT)")
    nat = ns == np.iinfo(np.int64).min
    if nat.any():
        i = int(np.argmax(nat))
        raise IngestError(f"{where}{place(i)}: time ({column}) is missing (NaT)")
    t = (ns - ns[0]).astype(float) / 1e9
    start = pd.Timestamp(int(ns[0]), unit="ns", tz="UTC") if absolute else None
    return TimeAxis(t, start, tuple(findings), note)


def _parse_iso(arr, where, column, place) -> TimeAxis:
    s = pd.Series(arr, dtype="object")
    empty = s.isna() | (s.astype(str).str.strip() == "")
    if empty.any():
        i = int(np.argmax(empty.to_numpy()))
        raise IngestError(f"{where}{place(i)}: time ({column}) is empty; every row needs a time")
    first = str(s.iloc[0]).strip()
    aware = bool(_TZ_RE.search(first))
    findings = []
    try:
        dt = pd.to_datetime(s, format="ISO8601", utc=aware)
    except (ValueError, TypeError, OverflowError):
        bad = pd.to_datetime(s, format="ISO8601", utc=aware, errors="coerce").isna().to_numpy()
        i = int(np.argmax(bad)) if bad.any() else 0
        raise IngestError(
            f"{where}{place(i)}: time ({column}) {str(s.iloc[i])[:40]!r} is not a number or an "
            f"ISO 8601 time stamp (mixed time zones also fail); fix the cell or declare the time unit"
        ) from None
    if not aware:
        if getattr(dt.dt, "tz", None) is None:
            msg = (f"{where}time stamps in {column!r} carry no time zone; assumed UTC "
                   f"(first {first!r}); add an offset (e.g. 'Z') if that is wrong")
            _warn(msg)
            findings.append(QualityFinding("units_assumed", msg, severity="warning"))
            dt = dt.dt.tz_localize("UTC")
    ns = dt.dt.tz_convert("UTC").dt.as_unit("ns").to_numpy(dtype="datetime64[ns]").view("int64")
    return _from_ns(ns, True, "ISO 8601 time stamps", findings, where, column, place)


# --- the uniform grid -----------------------------------------------------------------

@dataclass(frozen=True)
class UniformResult:
    """Channels on a uniform grid.

    ``first_s`` is the time (on the input time axis) of grid sample 0;
    ``order`` is the permutation applied to the input rows (None if none) and
    ``keep`` the mask of rows kept after dropping duplicated time stamps.
    """

    fs_hz: float
    first_s: float
    channels: dict
    findings: tuple
    history: tuple
    order: np.ndarray | None = None
    keep: np.ndarray | None = None
    effective_fs_hz: float = np.nan


def _snap_rate(fs: float, rel: float) -> float:
    r = round(fs)
    return float(r) if r > 0 and abs(fs - r) <= rel * fs else float(fs)


def uniformize(
    time_s,
    data: dict,
    *,
    fs_hz: float | None = None,
    sort_time: bool = False,
    source: str = "",
    place: Place = _row_place,
    gap_factor: float = GAP_FACTOR,
) -> UniformResult:
    """Put channels sampled at ``time_s`` on a uniform grid, reporting what was found.

    Parameters
    ----------
    time_s : ndarray
        Sample times [s] in file order.
    data : dict of str to ndarray
        Channel name to values (same length as ``time_s``), already in m/s^2.
    fs_hz : float, optional
        Requested output rate [Hz]; default: the effective rate.
    sort_time : bool
        Sort rows whose time goes backwards (by less than a gap) instead of refusing.
    source : str
        File name for messages.
    place : callable(int) -> str
        Describes input row ``i`` (``"line 1822"``).
    gap_factor : float
        Steps longer than this many median steps are gaps.

    Returns
    -------
    UniformResult

    Raises
    ------
    IngestError
        Fewer than two samples; time going backwards (without ``sort_time``);
        a backward clock step larger than a gap (sorting would interleave two
        stretches); a channel with no finite value; a gap so long that the
        grid would be mostly empty.
    """
    where = _where(source)
    t = np.asarray(time_s, dtype=float)
    n = t.size
    if n < 2:
        raise IngestError(f"{where}only {n} sample(s); at least two are needed to know the sample rate")
    findings: list[QualityFinding] = []
    history: list[str] = []
    dt = np.diff(t)
    dmin, dmax = float(dt.min()), float(dt.max())
    # exactly uniform (up to float rounding of the time stamps): nothing to check or move
    tol = 8 * np.finfo(float).eps * max(abs(t[0]), abs(t[-1])) + 1e-15
    if dmin > 0 and dmax - dmin <= tol and (fs_hz is None or abs(fs_hz * (t[-1] - t[0]) / (n - 1) - 1) < 1e-6):
        return _exactly_uniform(t, data, where, place)
    pos = dt[dt > 0]
    if pos.size == 0:
        raise IngestError(f"{where}all {n} rows have the same time stamp; no sample rate")
    med = float(np.median(pos))
    order = None
    back = np.flatnonzero(dt < 0)
    if back.size:
        i = int(back[0])
        big = back[-dt[back] > gap_factor * med]
        if big.size:
            j = int(big[0])
            raise IngestError(
                f"{where}{place(j + 1)}: the clock jumps back by {-dt[j]:.6g} s "
                f"({t[j + 1]:.6g} s after {t[j]:.6g} s); sorting would interleave two stretches "
                f"of the log; split the file at that line"
            )
        if not sort_time:
            raise IngestError(
                f"{where}{place(i + 1)}: time goes backwards ({t[i + 1]:.6g} s after "
                f"{t[i]:.6g} s); sort the file or pass --sort-time"
            )
        order = np.argsort(t, kind="stable")
        t = t[order]
        data = {k: np.asarray(v)[order] for k, v in data.items()}
        msg = (f"{where}time went backwards at {back.size} row(s) (first at {place(i + 1)}); "
               f"rows sorted by time (--sort-time)")
        _warn(msg)
        findings.append(QualityFinding("time_backwards", msg, count=int(back.size)))
        history.append(f"sorted {back.size} out-of-order row(s) by time")
        dt = np.diff(t)
    keep = None
    dup = dt == 0
    if dup.any():
        keep = np.concatenate(([True], ~dup))
        i = int(np.argmax(dup))
        first_place = place(i + 1) if order is None else f"{int(dup.sum())} rows"
        msg = (f"{where}{int(dup.sum())} row(s) repeat the previous time stamp (first at "
               f"{first_place}); kept the first row of each time stamp")
        _warn(msg)
        findings.append(QualityFinding("duplicate_samples", msg, count=int(dup.sum())))
        t = t[keep]
        data = {k: np.asarray(v)[keep] for k, v in data.items()}
        dt = np.diff(t)
        n = t.size
    n_inf = _count_inf(data)
    data = {k: _inf_to_nan(v) for k, v in data.items()}
    findings += _value_findings(data, where, place if order is None and keep is None else None, n_inf)
    fs_eff = 1.0 / med
    gaps = np.flatnonzero(dt > gap_factor * med)
    findings += _gap_findings(t, gaps, where)
    span = t[-1] - t[0]
    k = np.rint((t - t[0]) * fs_eff)
    fs_fit = k[-1] / span if span > 0 else fs_eff
    k = np.rint((t - t[0]) * fs_fit)
    resid = np.abs((t - t[0]) * fs_fit - k)
    lattice = bool(resid.max() < LATTICE_TOLERANCE) and bool(np.all(np.diff(k) > 0))
    fs_lat = _snap_rate(fs_fit, 1e-8)
    want = None if fs_hz is None else float(fs_hz)
    if lattice and (want is None or abs(want - fs_lat) <= 1e-6 * fs_lat):
        n_grid = int(k[-1]) + 1
        _check_grid(n_grid, n, t, gaps, where)
        if n_grid == n:
            channels = data
            history.append(f"uniform at {fs_lat:.6g} Hz (time stamps on a regular lattice); "
                           f"samples copied exactly, not resampled")
        else:
            idx = k.astype(np.int64)
            channels = {}
            for name, v in data.items():
                out = np.full(n_grid, np.nan)
                out[idx] = v
                channels[name] = out
            history.append(f"uniform at {fs_lat:.6g} Hz (regular lattice with {n_grid - n} missing "
                           f"sample(s)); samples copied exactly to their grid positions, gaps NaN")
        if resid.max() > 0.01:
            history.append(f"time stamps jitter by up to {resid.max():.0%} of a sample; "
                           f"taken as uniformly sampled")
        fs_out = fs_lat
    else:
        fs_out = want if want is not None else _snap_rate(fs_eff, 0.005)
        channels = _resample(t, data, fs_eff, fs_out, gap_factor * med, where, gaps, history)
        for name, v in channels.items():
            if not np.isfinite(v).any():  # interpolation between NaN cells left nothing
                raise IngestError(f"{where}channel {name} has no valid sample on the uniform grid "
                                  f"(its few numbers all neighbour empty cells); nothing to analyse")
    findings += _rate_findings(fs_out, fs_eff, where)
    return UniformResult(
        fs_hz=float(fs_out), first_s=float(t[0]), channels=channels, findings=tuple(findings),
        history=tuple(history), order=order, keep=keep, effective_fs_hz=fs_eff,
    )


def _exactly_uniform(t, data, where, place) -> UniformResult:
    n = t.size
    fs = _snap_rate((n - 1) / (t[-1] - t[0]), 1e-8)
    n_inf = _count_inf(data)
    data = {k: _inf_to_nan(v) for k, v in data.items()}
    findings = _value_findings(data, where, place, n_inf) + _rate_findings(fs, fs, where)
    history = (f"uniform at {fs:.6g} Hz (constant time step); samples copied exactly, not resampled",)
    return UniformResult(fs_hz=fs, first_s=float(t[0]), channels=data, findings=tuple(findings),
                         history=history, effective_fs_hz=fs)


def _inf_to_nan(v) -> np.ndarray:
    """float64 values with +-inf (overflowed cells such as ``1e309``) as NaN: not data.

    Counted with the NaN cells by :func:`_value_findings` (``n_inf`` says how many were infinite).
    """
    v = np.asarray(v, dtype=float)
    if np.isfinite(v.sum()):  # the common case: one pass, no mask
        return v
    inf = np.isinf(v)
    return np.where(inf, np.nan, v) if inf.any() else v


def _count_inf(data: dict) -> dict:
    out = {}
    for k, v in data.items():
        v = np.asarray(v, dtype=float)
        out[k] = 0 if np.isfinite(v.sum()) else int(np.count_nonzero(np.isinf(v)))
    return out


def _check_grid(n_grid, n, t, gaps, where):
    if n_grid > MAX_GRID_GROWTH * n and n_grid > 10_000_000:
        j = int(gaps[np.argmax(np.diff(t)[gaps])]) if gaps.size else 0
        raise IngestError(
            f"{where}a gap of {t[j + 1] - t[j]:.6g} s (after {t[j]:.6g} s) would make the uniform "
            f"grid {n_grid} samples long for {n} samples of data; probably a clock jump - "
            f"split the file there"
        )


def _gap_findings(t, gaps, where) -> list[QualityFinding]:
    out = []
    for j in gaps[:MAX_GAP_FINDINGS]:
        j = int(j)
        a, b = t[j] - t[0], t[j + 1] - t[0]
        what = "gap or forward clock jump" if b - a > 3600 else "gap"
        out.append(QualityFinding(
            "gap", f"{where}{what} of {b - a:.6g} s from {a:.6g} s to {b:.6g} s; left as NaN",
            start_s=float(a), end_s=float(b)))
    if gaps.size > MAX_GAP_FINDINGS:
        total = float(np.sum(np.diff(t)[gaps]))
        out.append(QualityFinding(
            "gap", f"{where}{gaps.size} gaps in all ({total:.6g} s); only the first "
            f"{MAX_GAP_FINDINGS} are listed", count=int(gaps.size)))
    if gaps.size:
        total = float(np.sum(np.diff(t)[gaps]))
        _warn(f"{where}{gaps.size} gap(s) totalling {total:.6g} s; left as NaN (windows touching "
              f"them are not evaluated)")
    return out


def _rate_findings(fs_out, fs_eff, where) -> list[QualityFinding]:
    out = [QualityFinding("sample_rate", f"{where}effective sample rate {fs_eff:.6g} Hz "
                          f"(from the median time step); output grid {fs_out:.6g} Hz", severity="info")]
    if fs_out < SPERLING_MIN_FS_HZ:
        msg = (f"{where}sample rate {fs_out:.6g} Hz is below {SPERLING_MIN_FS_HZ:g} Hz: the Sperling "
               f"band 0.5-40 Hz (GB/T 5599-2019) cannot be covered (Nyquist {fs_out / 2:.4g} Hz)")
        _warn(msg)
        out.append(QualityFinding("sample_rate", msg, severity="warning"))
    return out


def _value_findings(data: dict, where: str, place: Place | None, n_inf: dict | None = None) -> list[QualityFinding]:
    out = []
    for name, v in data.items():
        if np.isfinite(v.sum()):
            nn = 0
        else:
            nan = ~np.isfinite(v)
            nn = int(np.count_nonzero(nan))
        if nn == v.size:
            raise IngestError(f"{where}channel {name} has no numeric value at all")
        if nn:
            first = f" (first at {place(int(np.argmax(nan)))})" if place else ""
            k_inf = (n_inf or {}).get(name, 0)
            inf = f" ({k_inf} of them infinite, e.g. an overflowed 1e309)" if k_inf else ""
            msg = (f"{where}{name}: {nn} empty or NaN cell(s){inf}{first}; left as NaN, windows touching "
                   f"them are not evaluated")
            _warn(msg)
            out.append(QualityFinding("nan", msg, channel=name, count=nn))
        clip = _clipping(v)
        if clip:
            _warn(f"{where}{name}: {clip}")
            out.append(QualityFinding("clipping", f"{where}{name}: {clip}", channel=name))
    held = _held_share(data)
    if held > HOLD_SHARE:
        msg = (f"{where}{held:.0%} of the rows repeat the previous row exactly (sample-and-hold?); "
               f"the information rate is about {1 - held:.0%} of the sample rate and content above "
               f"half of it is not real")
        _warn(msg)
        out.append(QualityFinding("duplicate_samples", msg, count=None))
    return out


def _held_share(data: dict) -> float:
    same = None
    for v in data.values():
        s = v[1:] == v[:-1]
        same = s if same is None else (same & s)
    return float(same.mean()) if same is not None and same.size else 0.0


def _clipping(v: np.ndarray, min_run: int = 4, min_runs: int = 2) -> str | None:
    """A message if ``v`` has flat runs at its extreme values (a saturated sensor)."""
    if v.size < 10:
        return None
    hi, lo = np.nanmax(v), np.nanmin(v)
    if not np.isfinite(hi):
        return None
    if hi == lo:
        return "the channel is constant (dead sensor or wrong column?)"
    parts = []
    for label, ext in (("maximum", hi), ("minimum", lo)):
        at = v == ext
        if np.count_nonzero(at) < min_run * min_runs:
            continue
        edges = np.diff(np.concatenate(([0], at.view(np.int8), [0])))
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        runs = ends - starts
        long = runs[runs >= min_run]
        if long.size >= min_runs:
            parts.append(f"{long.size} flat runs ({int(long.sum())} samples) at its {label} {ext:.6g}")
    if not parts:
        return None
    return "; ".join(parts) + " - clipped at the sensor range?"


def _resample(t, data, fs_eff, fs_out, gap_s, where, gaps, history) -> dict:
    """Linear (and, when lowering the rate, anti-aliased) resampling onto a uniform grid."""
    f_mid = fs_eff if fs_out < fs_eff * (1 - 1e-6) else fs_out
    n_mid = int(np.floor((t[-1] - t[0]) * f_mid + 1e-9)) + 1
    if n_mid > 200_000_000:
        raise IngestError(f"{where}resampling to {f_mid:.6g} Hz would need {n_mid} samples; "
                          f"choose a lower rate")
    tg = t[0] + np.arange(n_mid) / f_mid
    j = np.clip(np.searchsorted(t, tg, side="right") - 1, 0, t.size - 2)
    in_gap = (t[j + 1] - t[j]) > gap_s
    exact = np.isclose(tg, t[j], rtol=0, atol=1e-9) | np.isclose(tg, t[j + 1], rtol=0, atol=1e-9)
    in_gap &= ~exact
    out = {}
    for name, v in data.items():
        g = np.interp(tg, t, v)
        g[in_gap] = np.nan
        out[name] = g
    d = np.diff(t)
    jitter = float(np.percentile(np.abs(d - 1 / fs_eff), 95)) * fs_eff
    history.append(f"irregular time stamps (median step {1e3 / fs_eff:.4g} ms, 95th-percentile "
                   f"deviation {jitter:.0%} of a step): linearly interpolated onto a uniform "
                   f"{f_mid:.6g} Hz grid; points inside gaps (> {gap_s:.4g} s) left NaN")
    if f_mid == fs_out:
        return out
    from scipy.signal import butter, sosfiltfilt

    sos = butter(8, 0.8 * (fs_out / 2), fs=f_mid, output="sos")
    n_out = int(np.floor((n_mid - 1) / f_mid * fs_out + 1e-9)) + 1
    to = np.arange(n_out) / fs_out
    res = {}
    for name, g in out.items():
        y = np.full_like(g, np.nan)
        ok = np.isfinite(g)
        edges = np.diff(np.concatenate(([0], ok.view(np.int8), [0])))
        for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
            seg = g[a:b]
            y[a:b] = sosfiltfilt(sos, seg) if seg.size > 3 * 2 * sos.shape[0] * 3 else seg
        ri = to * f_mid
        i0 = np.clip(np.floor(ri).astype(np.int64), 0, n_mid - 2)
        w = ri - i0
        res[name] = y[i0] * (1 - w) + y[i0 + 1] * w
    history.append(f"anti-aliased to {fs_out:.6g} Hz: 8th-order zero-phase Butterworth low-pass at "
                   f"{0.4 * fs_out:.4g} Hz per gap-free segment, then linear interpolation")
    return res


class StreamGrid:
    """Block-wise version of :func:`uniformize` for logs that do not fit in memory.

    Feed consecutive batches of ``(time_s, {channel: values})`` with
    :meth:`push`; each call returns the new uniform-grid samples.  The rate is
    fixed up front (from the first batch, see :func:`stream_rate`).  Lattice
    batches are copied exactly to their grid positions, irregular ones are
    linearly interpolated (including across the batch boundary); gaps are
    ``NaN`` and listed in :attr:`findings`.  Time going backwards raises
    (streaming cannot sort; read the file whole with ``sort_time``).
    """

    def __init__(self, fs_hz: float, gap_s: float, source: str = "", place: Place = _row_place):
        self.fs_hz = float(fs_hz)
        self.gap_s = float(gap_s)
        self.where = _where(source)
        self.place = place
        self.t0: float | None = None
        self.next_k = 0
        self.rows = 0
        self._prev_t: float | None = None
        self._prev_v: dict | None = None
        self.findings: list[QualityFinding] = []
        self.duplicates = 0
        self.interpolated = False
        self.n_gaps = 0

    def push(self, t, data: dict) -> dict:
        t = np.asarray(t, dtype=float)
        data = {k: _inf_to_nan(v) for k, v in data.items()}
        base_row = self.rows
        self.rows += t.size
        if t.size == 0:
            return {k: np.empty(0) for k in data}
        if self.t0 is None:
            self.t0 = float(t[0])
        fast = self._contiguous(t, data)
        if fast is not None:
            return fast
        if self._prev_t is not None:
            T = np.concatenate(([self._prev_t], t))
            V = {k: np.concatenate(([self._prev_v[k]], v)) for k, v in data.items()}
            off = base_row - 1
        else:
            T, V, off = t, data, base_row
        dt = np.diff(T)
        if np.any(dt < 0):
            i = int(np.argmax(dt < 0))
            raise IngestError(
                f"{self.where}{self.place(off + i + 1)}: time goes backwards ({T[i + 1]:.6g} s after "
                f"{T[i]:.6g} s); a streamed log cannot be sorted - read it whole with --sort-time"
            )
        if np.any(dt == 0):
            keep = np.concatenate(([True], dt != 0))
            self.duplicates += int((~keep).sum())
            T = T[keep]
            V = {k: v[keep] for k, v in V.items()}
            dt = np.diff(T)
        for j in np.flatnonzero(dt > self.gap_s):
            self.n_gaps += 1
            if self.n_gaps <= MAX_GAP_FINDINGS:
                a, b = T[j] - self.t0, T[j + 1] - self.t0
                self.findings.append(QualityFinding(
                    "gap", f"{self.where}gap of {b - a:.6g} s from {a:.6g} s to {b:.6g} s; left as NaN",
                    start_s=float(a), end_s=float(b)))
        g = (T - self.t0) * self.fs_hz
        k = np.rint(g)
        lattice = bool(np.all(np.abs(g - k) < LATTICE_TOLERANCE)) and bool(np.all(np.diff(k) > 0))
        if lattice:
            k_end = int(k[-1])
            n_out = k_end - self.next_k + 1
            sel = k >= self.next_k
            idx = (k[sel] - self.next_k).astype(np.int64)
            out = {}
            for name, v in V.items():
                o = np.full(max(n_out, 0), np.nan)
                o[idx] = v[sel]
                out[name] = o
        else:
            self.interpolated = True
            k_end = int(np.floor(g[-1] + 1e-9))
            grid = np.arange(self.next_k, k_end + 1)
            tg = self.t0 + grid / self.fs_hz
            j = np.clip(np.searchsorted(T, tg, side="right") - 1, 0, max(T.size - 2, 0))
            out = {}
            if T.size >= 2:
                in_gap = (T[j + 1] - T[j]) > self.gap_s
                in_gap &= ~(np.isclose(tg, T[j], rtol=0, atol=1e-9) |
                            np.isclose(tg, T[j + 1], rtol=0, atol=1e-9))
            else:
                in_gap = np.zeros(tg.size, bool)
            for name, v in V.items():
                o = np.interp(tg, T, v) if T.size >= 2 else np.full(tg.size, v[-1])
                o[in_gap] = np.nan
                out[name] = o
        self.next_k = max(self.next_k, k_end + 1)
        self._prev_t = float(T[-1])
        self._prev_v = {k: float(v[-1]) for k, v in V.items()}
        return out

    def _contiguous(self, t: np.ndarray, data: dict) -> dict | None:
        """The common case, without copies: every stamp on the grid, one sample after the other.

        The batch starts at the next grid index and steps by exactly one index, so there is
        nothing to fill, drop or interpolate (no gap, duplicate or backward step can hide in it).
        Returns the batch's channels as they are, or None for the general path.
        """
        g = (t - self.t0) * self.fs_hz
        k = np.rint(g)
        if k[0] != self.next_k or (k.size > 1 and not np.all(np.diff(k) == 1.0)):
            return None
        if not np.all(np.abs(g - k) < LATTICE_TOLERANCE):
            return None
        self.next_k = int(k[-1]) + 1
        self._prev_t = float(t[-1])
        self._prev_v = {name: float(v[-1]) for name, v in data.items()}
        return data

    def summary_findings(self) -> list[QualityFinding]:
        """Findings known only at the end of the stream (duplicates, gap count)."""
        out = []
        if self.duplicates:
            out.append(QualityFinding(
                "duplicate_samples", f"{self.where}{self.duplicates} row(s) repeat the previous time "
                f"stamp; kept the first row of each time stamp", count=self.duplicates))
        if self.n_gaps > MAX_GAP_FINDINGS:
            out.append(QualityFinding("gap", f"{self.where}{self.n_gaps} gaps in all; only the first "
                                      f"{MAX_GAP_FINDINGS} are listed", count=self.n_gaps))
        return out


def stream_rate(time_s, fs_hz: float | None = None) -> tuple[float, float, bool]:
    """Rate for :class:`StreamGrid` from a first batch: ``(fs_hz, median_dt_s, lattice)``.

    Same rule as :func:`uniformize`: the median step; on a regular lattice the
    least-squares lattice rate (snapped to a whole Hz within 1e-8), otherwise
    the median rate (snapped to a whole Hz within 0.5 %).
    """
    t = np.asarray(time_s, float)
    dt = np.diff(t)
    pos = dt[dt > 0]
    if pos.size == 0:
        raise IngestError("cannot find a sample rate: the first rows have no time step")
    med = float(np.median(pos))
    fs_eff = 1.0 / med
    span = t[-1] - t[0]
    k = np.rint((t - t[0]) * fs_eff)
    fs_fit = k[-1] / span if span > 0 else fs_eff
    k = np.rint((t - t[0]) * fs_fit)
    lattice = bool(np.abs((t - t[0]) * fs_fit - k).max() < LATTICE_TOLERANCE)
    if fs_hz is not None:
        return float(fs_hz), med, lattice
    return (_snap_rate(fs_fit, 1e-8) if lattice else _snap_rate(fs_eff, 0.005)), med, lattice
