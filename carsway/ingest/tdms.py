"""NI TDMS files (LabVIEW, DIAdem, NI DAQ), read lazily with npTDMS.

* Detection: every TDMS segment starts with the lead-in tag ``"TDSm"``
  (NI TDMS file format internal structure); ``.tdms_index`` files
  (``"TDSh"``) are not data files.
* The file is opened with ``TdmsFile.open`` (metadata only); a channel's
  samples are read only if carsway uses the channel.
* Time of a channel, first hit wins:

  1. waveform properties ``wf_increment`` [s], ``wf_start_offset`` [s] and
     ``wf_start_time`` (absolute; sample k at ``wf_start_time +
     wf_start_offset + k wf_increment``).  Channels of one file may carry
     different start times with zero offsets (npTDMS issue #41): every
     channel is put on its own absolute time, never on the first channel's;
  2. a time channel in the same group with as many samples: a TDMS timestamp
     channel, or a numeric channel named like a time (``Time``, ``t``,
     ``time_s`` ...) or mapped to ``time`` (unit from ``unit_string``).

  Channels with neither are not used (a finding).
* **TDMS timestamps are UTC** (seconds since 1904-01-01 UTC); npTDMS returns
  them as UTC ``datetime64``.  DIAdem displays local time, hence the "2 h
  shift" reports (npTDMS #142, #328; data-formats.md 1.6): carsway never
  applies a local offset.
* Units from the ``unit_string`` property; comments from ``description``;
  scaling (``NI_Scaling_*``) is applied by npTDMS.
* Metadata: root properties (``name``, ``author``, ``vehicle`` ...).

npTDMS is an optional dependency (``pip install carsway[tdms]``).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pandas as pd

if importlib.util.find_spec("nptdms") is None:  # optional dependency: ImportError keeps the reader unregistered
    raise ImportError("nptdms is not installed")
# nptdms itself is imported by the reader when a TDMS file is read

from carsway.errors import IngestError
from carsway.ingest.columns import _is_time_name, normalise_unit, tokens
from carsway.ingest.daq import DaqChannel, TimeBase, file_metadata, library_log_findings, recording_from_daq
from carsway.ingest.registry import Reader, ReadOptions, register
from carsway.ingest.timebase import parse_time
from carsway.recording import QualityFinding


def sniff_tdms(path: Path, head: bytes) -> bool:
    """True if the head starts with a TDMS segment lead-in (``TDSm``)."""
    return head[:4] == b"TDSm"


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0][:160] if text else type(exc).__name__


def _utc(value) -> pd.Timestamp | None:
    """A TDMS timestamp property (UTC datetime64 from npTDMS) as an aware Timestamp."""
    if value is None:
        return None
    try:
        ts = pd.Timestamp(value)
    except (TypeError, ValueError):
        return None
    if ts is pd.NaT:
        return None
    return ts.tz_localize("UTC") if ts.tzinfo is None else ts.tz_convert("UTC")


def _read_channel(ch, source: str, label: str):
    def load():
        try:
            return np.asarray(ch[:])
        except MemoryError:
            raise
        except Exception as exc:  # npTDMS raises several types for truncated data
            raise IngestError(f"{source}: channel {label!r} cannot be read ({_first_line(exc)}); "
                              f"the file may be truncated") from None
    return load


def _is_datetime(ch) -> bool:
    return ch.dtype is not None and np.dtype(ch.dtype).kind == "M"


def _is_time_channel(ch, options: ReadOptions) -> bool:
    cmap = options.channel_map or {}
    if cmap.get(ch.name) == "time" or cmap.get(f"{ch.group_name}/{ch.name}") == "time":
        return True
    if options.time_column in (ch.name, f"{ch.group_name}/{ch.name}"):
        return True
    if _is_datetime(ch):
        return True
    return _is_time_name(tokens(ch.name)) and "wf_increment" not in ch.properties


def _time_channel_loader(ch, source: str, label: str):
    raw = _read_channel(ch, source, label)

    def load():
        v = raw()
        unit = normalise_unit(str(ch.properties.get("unit_string", "") or "")) or "auto"
        if unit not in ("s", "ms", "us", "ns", "auto"):
            unit = "auto"
        return parse_time(v, unit if v.dtype.kind != "M" else "auto", source, label)
    return load


def _group_time_base(group, options, source):
    """``(TimeBase, time channel name)`` of a group's time channel, or ``(None, None)``."""
    tcs = [c for c in group.channels() if _is_time_channel(c, options)]
    if not tcs:
        return None, None
    tc = tcs[0]
    label = f"{group.name}/{tc.name}"
    loader = _time_channel_loader(tc, source, label)
    cache: dict = {}

    def axis():
        if "axis" not in cache:
            cache["axis"] = loader()
        return cache["axis"]

    if _is_datetime(tc):
        # absolute: seconds after the first stamp, with that stamp as the start
        start = _first_stamp(tc, source, label)
    else:
        start = _utc(tc.properties.get("wf_start_time"))
    base = TimeBase(key=f"tc:{label}", label=f"time channel {label!r}", start_utc=start,
                    load_time=lambda: axis().time_s + _offset(axis(), start))
    return base, tc.name


def _first_stamp(tc, source, label):
    try:
        v = tc[0:1]
    except Exception as exc:
        raise IngestError(f"{source}: time channel {label!r} cannot be read ({_first_line(exc)})") from None
    return _utc(v[0]) if len(v) else None


def _offset(axis, start) -> float:
    """Seconds from ``start`` to the axis zero (0 for relative axes or the same start)."""
    if start is None or axis.start_time_utc is None:
        return 0.0
    return (axis.start_time_utc - start).total_seconds()


def _waveform_base(ch, label: str) -> TimeBase | None:
    props = ch.properties
    inc = props.get("wf_increment")
    try:
        inc = float(inc)
    except (TypeError, ValueError):
        return None
    if not np.isfinite(inc) or inc <= 0:
        return None
    try:
        off = float(props.get("wf_start_offset", 0.0) or 0.0)
    except (TypeError, ValueError):
        off = 0.0
    start = _utc(props.get("wf_start_time"))
    n = len(ch)
    key = f"wf:{start}:{off!r}:{inc!r}:{n}"
    return TimeBase(key=key, label=f"waveform of {label!r} ({1 / inc:.6g} Hz)", start_utc=start,
                    load_time=lambda: off + np.arange(n) * inc)


def _describe(f, options, source):
    channels, bases, findings = [], {}, []
    for group in f.groups():
        tbase, tname = _group_time_base(group, options, source)
        for ch in group.channels():
            if ch.name == tname:
                continue
            label = f"{group.name}/{ch.name}"
            base = _waveform_base(ch, label)
            if base is None and tbase is not None and len(ch) == len(group[tname]):
                base = tbase
            if base is None:
                findings.append(QualityFinding(
                    "other", f"{source}: channel {label!r} has no waveform timing (wf_increment) and "
                    f"its group no time channel of its length; not used", severity="info"))
                continue
            bases.setdefault(base.key, base)
            props = ch.properties
            channels.append(DaqChannel(
                name=ch.name, group=group.name, base=base.key,
                unit=str(props.get("unit_string", "") or ""),
                comment=str(props.get("description", "") or props.get("NI_ChannelName", "") or ""),
                load=_read_channel(ch, source, label),
                aliases=tuple({str(props["NI_ChannelName"])} - {ch.name}) if props.get("NI_ChannelName") else (),
            ))
    return channels, bases, findings


def read_tdms_log(path, options: ReadOptions | None = None):
    """Read a TDMS file into a :class:`Recording` (or a GpsLog if it holds only GPS).

    Parameters
    ----------
    path : path
        The ``.tdms`` file.
    options : ReadOptions, optional
        ``channel_map`` keys may be channel names or ``"<group>/<channel>"``.

    Returns
    -------
    Recording or GpsLog

    Raises
    ------
    IngestError
        Unreadable or truncated file, channels without timing, a mapped channel
        with a non-acceleration unit, bad time stamps.
    ChannelError
        No acceleration or GPS channel recognised.
    """
    options = options or ReadOptions()
    path = Path(path)
    source = str(path)
    lib_findings: list = []
    with library_log_findings("nptdms", source, lib_findings):
        out = _read(path, options, source)
    return out.with_quality(*lib_findings) if lib_findings and hasattr(out, "with_quality") else out


def _read(path: Path, options: ReadOptions, source: str):
    from nptdms import TdmsFile

    try:
        f = TdmsFile.open(path)
    except MemoryError:
        raise
    except Exception as exc:  # npTDMS raises ValueError, KeyError, struct.error ... on corrupt files
        raise IngestError(f"{source}: not a readable TDMS file ({_first_line(exc)}); it may be "
                          f"truncated or corrupt") from None
    try:
        channels, bases, findings = _describe(f, options, source)
        if not channels:
            raise IngestError(f"{source}: the TDMS file has no timed data channels")
        md = file_metadata(dict(f.properties), prefix="tdms_")
        return recording_from_daq(
            channels, bases, source=source, options=options, reader="tdms", metadata=md,
            findings=tuple(findings),
            history=(f"TDMS: {len(f.groups())} group(s), opened lazily (only the channels used are "
                     f"read); TDMS time stamps are UTC",),
        )
    finally:
        f.close()


READER = register(Reader(
    name="tdms",
    description="NI TDMS file (npTDMS; waveform timing or time channels, UTC)",
    kind="both",
    suffixes=(".tdms",),
    sniff=sniff_tdms,
    read=read_tdms_log,
    priority=60,
))
