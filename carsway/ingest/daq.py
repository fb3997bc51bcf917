"""Channels of DAQ files (MDF4, TDMS) on several time bases -> one Recording.

A DAQ file holds named channels, each with a unit and a comment, grouped by
time base (an MDF4 channel group and its master channel; a TDMS waveform's
``wf_start_time``/``wf_increment`` or a group's time channel).  The format
readers (:mod:`carsway.ingest.mdf`, :mod:`carsway.ingest.tdms`) describe
them as :class:`DaqChannel` and :class:`TimeBase` objects with lazy loaders,
and :func:`recording_from_daq` does the rest the same way for both:

1. names: a channel is known by its own name when that is unique in the file,
   else by ``"<group>/<name>"``; both forms (and MDF display names) are
   accepted as ``channel_map`` keys;
2. mapping: :func:`carsway.ingest.columns.plan_columns` on the names (channel
   map, canonical names, recognised names); a channel whose *name* says
   nothing but whose *comment* names an acceleration ("Carbody lateral
   acceleration front") is mapped from the comment (said in the history);
3. units from the file's metadata: ``g`` and ``m/s^2`` (any spelling carsway
   knows) are used as declared; an auto-recognised channel with another unit
   (``deg/s``, ``mV``) is not an acceleration and is left out (a finding); an
   explicitly mapped one is refused unless ``--accel-unit`` is given;
4. time: only the samples of the channels used are read.  The acceleration
   channels' time base with the highest rate is the grid; acceleration
   channels of slower bases are linearly interpolated onto it (a finding says
   so: their content above their own Nyquist frequency is absent; outside
   their own time span they are NaN, and their samples outside the grid's span
   are not used).  The file is never merged onto the union of all time stamps;
5. GPS channels (latitude/longitude[/speed/altitude]) keep their own time
   base and become the recording's track on the same clock.
"""

from __future__ import annotations

import logging
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
import pandas as pd

from carsway.errors import ChannelError, DataQualityWarning, IngestError
from carsway.ingest.columns import (
    ACCEL_UNITS,
    SPEED_UNITS,
    normalise_unit,
    plan_columns,
    recognise_channel,
    speed_to_mps,
)
from carsway.ingest.common import recording_from_columns, track_from_columns
from carsway.ingest.registry import GpsLog, ReadOptions
from carsway.ingest.timebase import GAP_FACTOR, TimeAxis
from carsway.recording import QualityFinding


@dataclass(frozen=True)
class TimeBase:
    """A time base shared by some channels.

    ``load_time()`` returns seconds relative to ``start_utc`` (or to an
    arbitrary zero shared by all relative bases of the file when
    ``start_utc`` is None); ``label`` names it in messages.
    """

    key: str
    label: str
    start_utc: pd.Timestamp | None
    load_time: Callable[[], np.ndarray]


@dataclass(frozen=True)
class DaqChannel:
    """One data channel of a DAQ file.

    ``load()`` returns its samples (any numeric dtype; NaN for invalid
    samples); ``unit`` and ``comment`` are the file's own metadata.
    """

    name: str
    group: str
    base: str
    unit: str
    comment: str
    load: Callable[[], np.ndarray]
    aliases: tuple = ()


def _warn(msg: str) -> None:
    warnings.warn(msg, DataQualityWarning, stacklevel=4)


def display_names(channels: list[DaqChannel]) -> dict[str, DaqChannel]:
    """Unique display name -> channel (bare name, or ``group/name`` when the name repeats)."""
    count: dict[str, int] = {}
    for c in channels:
        count[c.name] = count.get(c.name, 0) + 1
    out: dict[str, DaqChannel] = {}
    for c in channels:
        name = c.name if count[c.name] == 1 else f"{c.group}/{c.name}"
        k = 2
        while name in out:  # the same group/name twice: number them
            name = f"{c.group}/{c.name} ({k})"
            k += 1
        out[name] = c
    return out


def _map_keys(cmap: dict | None, names: dict[str, DaqChannel], source: str) -> dict | None:
    """Translate channel-map keys given as ``group/name``, bare name or alias to display names."""
    if not cmap:
        return cmap
    lookup: dict[str, list[str]] = {}
    for disp, c in names.items():
        for key in {disp, c.name, f"{c.group}/{c.name}", *c.aliases}:
            lookup.setdefault(key, []).append(disp)
    out = {}
    for key, target in cmap.items():
        hits = sorted(set(lookup.get(key, [])))
        if len(hits) > 1:
            raise ChannelError(
                f"{source}: channel map key {key!r} matches several channels {hits}; "
                f"use the group/name form"
            )
        out[hits[0] if hits else key] = target
    return out


def _comment_map(names: dict[str, DaqChannel], options: ReadOptions, source: str):
    """Channel-map entries for channels recognised by their comment only, and history notes."""
    plan = plan_columns(list(names), options, source)
    taken = {cc.channel for cc in plan.channels}
    explicit = set((options.channel_map or {}))
    extra, notes = {}, []
    for disp in plan.ignored:
        c = names[disp]
        if disp in explicit or not c.comment:
            continue
        guess = recognise_channel(c.comment)
        if guess is None or guess[0] in taken:
            continue
        extra[disp] = guess[0]
        taken.add(guess[0])
        notes.append(f"{disp} -> {guess[0]} from its comment {c.comment[:60]!r}")
    return extra, notes


def _rate_hz(t: np.ndarray) -> float:
    d = np.diff(t[: 200_001])
    d = d[d > 0]
    return 1.0 / float(np.median(d)) if d.size else 0.0


def _same_length(t, v, disp, label, source, findings):
    """Cut a channel and its time base to the shorter of the two (a truncated file), said."""
    if t.size == v.size:
        return t, v
    k = min(t.size, v.size)
    msg = (f"{source}: channel {disp!r} holds {v.size} samples but its time base ({label}) {t.size}; "
           f"the file is truncated or inconsistent - the first {k} are used")
    _warn(msg)
    findings.append(QualityFinding("other", msg))
    return t[:k], v[:k]


def _fit_reference(t_ref, values, label, source, findings):
    """The grid's time base cut to the longest of its channels (a truncated file), said."""
    longest = max((v.size for v in values), default=t_ref.size)
    if longest != t_ref.size or any(v.size != longest for v in values):
        sizes = sorted({v.size for v in values})
        msg = (f"{source}: the channels of {label} hold {', '.join(map(str, sizes))} samples but the time "
               f"base {t_ref.size}; the file is truncated or inconsistent - missing samples are NaN")
        _warn(msg)
        findings.append(QualityFinding("other", msg))
    if longest > t_ref.size:
        raise IngestError(f"{source}: channels of {label} hold more samples ({longest}) than their time "
                          f"base ({t_ref.size}); the file is inconsistent")
    if longest == 0:
        raise IngestError(f"{source}: the channels of {label} hold no samples")
    return t_ref[:longest]


def _interp_onto(t_ref: np.ndarray, t: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Linear interpolation of ``v(t)`` at ``t_ref``; NaN outside ``t`` and inside gaps."""
    v = np.asarray(v, float)
    if t.size == 0:
        return np.full(t_ref.shape, np.nan)
    order = np.argsort(t, kind="stable")
    t, v = t[order], v[order]
    out = np.interp(t_ref, t, v, left=np.nan, right=np.nan)
    if t.size >= 2:
        d = np.diff(t)
        med = float(np.median(d[d > 0])) if np.any(d > 0) else np.inf
        j = np.clip(np.searchsorted(t, t_ref, side="right") - 1, 0, t.size - 2)
        out[(t[j + 1] - t[j]) > GAP_FACTOR * med] = np.nan
    return out


def _accel_unit(c: DaqChannel, disp: str, explicit: bool, options: ReadOptions, source: str):
    """``(unit or None, keep, finding or None)`` for an acceleration channel (module docstring, 3)."""
    raw = (c.unit or "").strip()
    nu = normalise_unit(raw) if raw else None
    if options.accel_unit:
        if raw and nu != options.accel_unit:
            return options.accel_unit, True, QualityFinding(
                "units_assumed", f"{source}: channel {disp!r}: the file says unit {raw!r}; "
                f"--accel-unit {options.accel_unit} used as declared", severity="info")
        return options.accel_unit, True, None
    if nu in ACCEL_UNITS:
        return nu, True, None
    if not raw:
        return None, True, None
    if explicit:
        raise IngestError(
            f"{source}: channel {disp!r} is mapped to an acceleration channel but its unit in the "
            f"file is {raw!r}, not g or m/s^2; declare --accel-unit if the values are accelerations "
            f"in one of those units"
        )
    return None, False, QualityFinding(
        "other", f"{source}: channel {disp!r} looks like an acceleration by its name but its unit "
        f"is {raw!r}; left out (map it explicitly and declare --accel-unit to use it)",
        severity="info")


def recording_from_daq(
    channels: list[DaqChannel],
    bases: dict[str, TimeBase],
    *,
    source: str,
    options: ReadOptions,
    reader: str,
    metadata: dict | None = None,
    findings: tuple = (),
    history: tuple = (),
):
    """Build a :class:`Recording` (or a :class:`GpsLog`) from DAQ channels.

    Parameters
    ----------
    channels : list of DaqChannel
        Every data channel of the file (time/master channels excluded).
    bases : dict of str to TimeBase
        The time bases the channels refer to.
    source : str
        File path for messages.
    options : ReadOptions
    reader : str
        Reader name for the history.
    metadata : dict, optional
        Metadata found in the file.
    findings, history : tuple
        What the format reader already found.

    Returns
    -------
    Recording or GpsLog

    Raises
    ------
    ChannelError
        No acceleration or GPS channel recognised; ambiguous channel-map keys.
    IngestError
        A mapped channel with a non-acceleration unit, non-numeric samples,
        bad time stamps.
    """
    names = display_names(channels)
    findings, history = list(findings), list(history)
    cmap = _map_keys(options.channel_map, names, source)
    opts = replace(options, channel_map=cmap)
    extra, notes = _comment_map(names, opts, source)
    if extra:
        opts = replace(opts, channel_map={**extra, **(cmap or {})})
        history.append("channels mapped from their comments: " + "; ".join(notes))
    plan = plan_columns(list(names), opts, source)
    explicit = set(cmap or {}) | set(extra)
    kept = []
    for cc in plan.channels:
        unit, keep, finding = _accel_unit(names[cc.source], cc.source, cc.source in explicit, options, source)
        if finding is not None:
            findings.append(finding)
        if keep:
            kept.append(replace(cc, unit=unit))
    plan = replace(plan, channels=tuple(kept), time=None)
    gps_roles = dict(plan.gps) if plan.has_gps else {}
    plan = replace(plan, gps={})
    if not plan.channels:
        if gps_roles:
            gbase = bases[names[gps_roles["latitude"]].base]
            track, gfind, ghist, start = _gps_track(names, bases, gps_roles, gbase.start_utc, 0.0,
                                                    options, source)
            return GpsLog(track=track, start_time_utc=start, quality=tuple(findings) + tuple(gfind),
                          history=tuple([f"read {source} ({reader}; GPS only)"] + history + ghist))
        listing = ", ".join(f"{n} [{c.unit or '-'}]" for n, c in list(names.items())[:30])
        raise ChannelError(
            f"{source}: no acceleration or GPS channels recognised (channels are {listing}); map them "
            f"with --channel NAME=carbody_y or [channels] in mapping.toml"
        )
    ref_key, t_ref, start = _reference_base(plan, names, bases)
    raw = {cc.source: _numeric(names[cc.source].load(), cc.source, source) for cc in plan.channels}
    t_ref = _fit_reference(t_ref, [raw[cc.source] for cc in plan.channels if names[cc.source].base == ref_key],
                           bases[ref_key].label, source, findings)
    columns = {}
    moved = []
    for cc in plan.channels:
        c = names[cc.source]
        values = raw[cc.source]
        if c.base != ref_key:
            t = _relative_to(bases[c.base], start, bases[ref_key], source)
            t, values = _same_length(t, values, cc.source, bases[c.base].label, source, findings)
            values = _interp_onto(t_ref, t, values)
            moved.append(f"{cc.source} ({bases[c.base].label}, {_rate_hz(t):.6g} Hz)")
        elif values.size < t_ref.size:  # shorter than its siblings: the rest is missing
            values = np.concatenate([values, np.full(t_ref.size - values.size, np.nan)])
        columns[cc.source] = values
    if moved:
        msg = (f"{source}: channels on another time base linearly interpolated onto the "
               f"{_rate_hz(t_ref):.6g} Hz time base of {bases[ref_key].label}: {', '.join(moved)}; "
               f"their content above their own Nyquist frequency is absent")
        _warn(msg)
        findings.append(QualityFinding("other", msg))
    if t_ref.size == 0:
        raise IngestError(f"{source}: {bases[ref_key].label} holds no samples")
    t0 = float(np.min(t_ref))
    axis_start = None if start is None else start + pd.Timedelta(t0, unit="s")
    note = (f"time base {bases[ref_key].label}" + (" (UTC)" if start is not None else " (relative)"))
    axis = TimeAxis(t_ref - t0, axis_start, (), note)
    rec = recording_from_columns(columns, source=source, options=opts, reader=reader, plan=plan,
                                 metadata=metadata, findings=tuple(findings), history=tuple(history),
                                 time_axis=axis)
    if gps_roles:
        track, gfind, ghist, _ = _gps_track(names, bases, gps_roles, start, t0, options, source,
                                            bases[ref_key])
        rec = rec.with_quality(*gfind).with_gps(track)
        for h in ghist:
            rec = rec.with_history(h)
    return rec


def _numeric(values, disp: str, source: str) -> np.ndarray:
    arr = np.asarray(values)
    if arr.ndim != 1 or arr.dtype.kind not in "fiub":
        raise IngestError(
            f"{source}: channel {disp!r} holds {arr.dtype} samples of shape {arr.shape}, not numbers; "
            f"map another channel"
        )
    return arr.astype(np.float64, copy=False)


def _reference_base(plan, names, bases):
    """The acceleration time base with the highest rate: ``(key, time_s, start_utc)``."""
    keys = []
    for cc in plan.channels:
        k = names[cc.source].base
        if k not in keys:
            keys.append(k)
    times = {k: np.asarray(bases[k].load_time(), float) for k in keys}
    for k, t in times.items():
        if t.size and not np.isfinite(t).all():
            i = int(np.argmax(~np.isfinite(t)))
            raise IngestError(f"{bases[k].label}: time stamp {i + 1} is missing or not a number; "
                              f"every sample needs a time")
    rates = {k: _rate_hz(t) for k, t in times.items()}
    ref = max(keys, key=lambda k: (rates[k], sum(names[c.source].base == k for c in plan.channels)))
    return ref, times[ref], bases[ref].start_utc


def _relative_to(base: TimeBase, start, ref: TimeBase, source: str) -> np.ndarray:
    """Times of ``base`` [s] on the reference base's zero ``start``."""
    t = np.asarray(base.load_time(), float)
    if start is None and base.start_utc is None:
        return t
    if start is None or base.start_utc is None:
        raise IngestError(
            f"{source}: {base.label} and {ref.label} cannot be put on one clock (one has absolute "
            f"time, the other not); map channels of one of them only"
        )
    return t + (base.start_utc - start).total_seconds()


def _gps_track(names, bases, roles, start, t0, options, source, ref=None):
    """The GPS track from the GPS channels' own time base, on the recording clock.

    ``start``/``t0``/``ref``: the recording's zero (UTC start, offset [s] and time base);
    for a GPS-only file the latitude channel's base is the reference.
    """
    lat_c = names[roles["latitude"]]
    base = bases[lat_c.base]
    ref = ref or base

    def clock(key):
        return _relative_to(bases[key], start, ref, source) - t0

    t = clock(lat_c.base)
    history = [f"GPS from the same file ({base.label}): same clock as the accelerometer"]

    def on_base(role):
        if role not in roles:
            return None
        c = names[roles[role]]
        v = _numeric(c.load(), roles[role], source)
        if c.base == lat_c.base:
            return v
        tc = clock(c.base)
        k = min(tc.size, v.size)  # a truncated file: what both hold
        return _interp_onto(t, tc[:k], v[:k])

    lat, lon = on_base("latitude"), on_base("longitude")
    speed = on_base("speed")
    fix = on_base("fix_quality")
    alt = on_base("altitude")
    k = min(v.size for v in (t, lat, lon, speed, fix, alt) if v is not None)
    if any(v.size != k for v in (t, lat, lon, speed, fix, alt) if v is not None):
        history.append(f"GPS channels and their time base differ in length (truncated file?); the "
                       f"first {k} samples used")
        t, lat, lon = t[:k], lat[:k], lon[:k]
        speed, fix, alt = (None if v is None else v[:k] for v in (speed, fix, alt))
    # thin only GPS held at every sample of a fast base (the base's own rate, not the grid's)
    track = track_from_columns(t, lat, lon, speed, fix, alt, source=source, dense_fs_hz=_rate_hz(t))
    findings = []
    if track is None:
        raise IngestError(f"{source}: GPS channels present but no sample has a position")
    if speed is not None:
        raw = (names[roles["speed"]].unit or "").strip()
        unit = options.speed_unit or (normalise_unit(raw) if raw else None)
        if unit is not None and unit not in SPEED_UNITS:
            raise IngestError(f"{source}: speed channel {roles['speed']!r} has unit {raw!r}; "
                              f"declare --speed-unit m/s|km/h|knots")
        ref = None
        if unit is None:
            from carsway.ingest.common import _reference_speed

            ref = _reference_speed(track)
        sp, sf = speed_to_mps(track.speed_mps, unit, source, ref)
        findings += sf
        track = replace(track, speed_mps=sp)
    if options.gps_offset_s:
        track = track.shifted(options.gps_offset_s)
        history.append(f"GPS shifted by the explicit offset {options.gps_offset_s:+.3f} s")
    return track, findings, history, start


class _Collect(logging.Handler):
    def __init__(self):
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record):
        self.messages.append(record.getMessage())


@contextmanager
def library_log_findings(logger_name: str, source: str, findings: list):
    """Turn a reader library's WARNING+ log records into findings (and keep them off stderr).

    npTDMS, for instance, logs "Data size 80 is not a multiple of the chunk size 800000000"
    when a segment declares more values than it holds; that belongs in the data-quality
    report, said once per distinct message.
    """
    handler = _Collect()
    # the library's module loggers may carry their own console handlers (npTDMS does):
    # swap them for the collector while reading
    names = [logger_name] + [n for n in list(logging.Logger.manager.loggerDict)
                             if n.startswith(logger_name + ".")]
    saved = []
    for n in names:
        log = logging.getLogger(n)
        saved.append((log, list(log.handlers), log.propagate, log.level))
        for h in list(log.handlers):
            log.removeHandler(h)
        log.addHandler(handler)
        log.propagate = False
        if log.level == logging.NOTSET or log.level > logging.WARNING:
            log.setLevel(logging.WARNING)
    try:
        yield handler.messages
    finally:
        for log, handlers, propagate, level in saved:
            log.removeHandler(handler)
            for h in handlers:
                log.addHandler(h)
            log.propagate = propagate
            log.setLevel(level)
    # only when the read succeeded (a failed read raises its own error)
    for msg in dict.fromkeys(handler.messages):
        text = f"{source}: {logger_name} reports: {msg[:300]}"
        warnings.warn(text, DataQualityWarning, stacklevel=3)
        findings.append(QualityFinding("other", text))


def file_metadata(items: dict, prefix: str = "") -> dict:
    """String metadata from a file's properties: carsway's keys as they are, others prefixed."""
    from carsway.ingest.common import METADATA_KEYS

    out = {}
    for k, v in items.items():
        if v is None or isinstance(v, (dict, list, tuple, bytes)):
            continue
        text = str(v).strip()
        if not text:
            continue
        key = str(k).strip().lower().replace(" ", "_")
        out[key if key in METADATA_KEYS else f"{prefix}{key}"] = text
    return out


__all__ = ["DaqChannel", "TimeBase", "display_names", "file_metadata", "library_log_findings",
           "recording_from_daq"]
