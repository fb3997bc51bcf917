"""ASAM MDF 3/4 measurement files (Vector, HBM, Dewesoft, IMC exports), read with asammdf.

* Detection: the file identifier ``"MDF     "`` (finalised) or ``"UnFinMF "``
  (MDF4 not finalised by the logger) in the first 8 bytes (ASAM MDF 4.1 IDBLOCK).
* Reading is per channel group, never ``MDF.to_dataframe()``: that merges every
  group onto the union of all time stamps and interpolates every signal onto
  it, which filled 200 GB of memory for a 150 MB file (asammdf issues #205,
  #818; data-formats.md 1.5).  Only the channels carsway uses are read, each
  with its own group's master (time) channel.
* Channel names, units and comments come from the file (``CNBLOCK`` name,
  the unit of the channel or of its conversion, the comment; display names
  are accepted as aliases); mapping onto canonical channels follows
  :mod:`carsway.ingest.daq` (channel map, canonical names, recognised names,
  recognised comments).
* Time: a group's master channel must be a time master (``sync_type`` 1;
  angle/distance/index masters are refused for that group).  Master values
  are seconds from the header start time; the start time (``HDBLOCK``, stored
  in UTC nanoseconds with a time-zone offset) is the recording's absolute
  start.  A naive start time (MDF 3) is taken as UTC with a finding.
* Invalid samples (MDF4 invalidation bits) become NaN.
* Metadata: the header's common properties (``vehicle``, ``car`` ... as they
  are; ``author``, ``project``, ``subject`` prefixed ``mdf_``) and description.

asammdf is LGPL-3.0 and an optional dependency (``pip install carsway[mdf]``);
without it this reader is not registered.
"""

from __future__ import annotations

import gc
import importlib.util
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

if importlib.util.find_spec("asammdf") is None:  # optional dependency: ImportError keeps the reader unregistered
    raise ImportError("asammdf is not installed")
# asammdf itself is imported by the reader when an MDF file is read (importing it costs 0.4 s)

from carsway.errors import DataQualityWarning, IngestError
from carsway.ingest.daq import DaqChannel, TimeBase, file_metadata, library_log_findings, recording_from_daq
from carsway.ingest.registry import Reader, ReadOptions, register
from carsway.recording import QualityFinding

_MAGIC = (b"MDF     ", b"UnFinMF ")
#: MDF4 CNBLOCK sync type of a time master channel (ASAM MDF 4.1 cn_sync_type).
_SYNC_TIME = 1


def sniff_mdf(path: Path, head: bytes) -> bool:
    """True if the head starts with an MDF file identifier."""
    return head[:8] in _MAGIC


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0][:160] if text else type(exc).__name__


def _collect_quietly() -> None:
    """Collect the half-built reader a failed ``MDF()`` leaves in a reference cycle, now.

    Its ``__del__`` raises (no ``_file`` attribute); left to the garbage collector it runs at
    a random later moment - inside ``compile()`` it corrupts CPython 3.11's AST recursion
    counter ("SystemError: AST constructor recursion depth mismatch").
    """
    hook = sys.unraisablehook
    sys.unraisablehook = lambda unraisable: None
    try:
        gc.collect()
    finally:
        sys.unraisablehook = hook


def _open(path: Path, scratch: str):
    """``MDF(path)``, its scratch copies in ``scratch``.

    asammdf copies an unfinalised MDF4 file (``UnFinMF``) into a temporary folder to finalise it
    in place, and leaves the copy behind when the read fails; a folder of our own that the caller
    removes leaves nothing in the system's temporary directory.
    """
    from asammdf import MDF

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return MDF(path, temporary_folder=scratch)
    except MemoryError:
        raise
    except Exception as exc:  # asammdf raises many types for corrupt files
        why = _first_line(exc)
    _collect_quietly()
    raise IngestError(f"{path}: not a readable MDF file ({why}); it may be truncated or corrupt")


def _start_utc(mdf, source: str, findings: list) -> pd.Timestamp | None:
    st = getattr(mdf.header, "start_time", None)
    if st is None:
        return None
    ts = pd.Timestamp(st)
    if ts.tzinfo is None:
        msg = f"{source}: the MDF start time {ts.isoformat()} carries no time zone; assumed UTC"
        warnings.warn(msg, DataQualityWarning, stacklevel=3)
        findings.append(QualityFinding("units_assumed", msg))
        return ts.tz_localize("UTC")
    return ts.tz_convert("UTC")


def _unit(ch) -> str:
    unit = getattr(ch, "unit", "") or ""
    if not unit and getattr(ch, "conversion", None) is not None:
        unit = getattr(ch.conversion, "unit", "") or ""
    return str(unit)


def _group_name(grp, gi: int) -> str:
    """The group's acquisition name, else ``group <i>`` (used in ``group/name`` channel keys)."""
    name = (getattr(grp.channel_group, "acq_name", "") or "").strip()
    return name or f"group {gi}"


def _loader(mdf, gi: int, ci: int, source: str, name: str):
    def load():
        try:
            # True keeps every sample and returns the bits (False drops the invalid samples,
            # which would leave the channel shorter than its master)
            sig = mdf.get(group=gi, index=ci, raw=False, ignore_invalidation_bits=True)
        except MemoryError:
            raise
        except Exception as exc:
            raise IngestError(f"{source}: channel {name!r} (group {gi}) cannot be read "
                              f"({_first_line(exc)}); the file may be truncated") from None
        x = np.asarray(sig.samples)
        inv = getattr(sig, "invalidation_bits", None)
        if inv is not None and x.dtype.kind in "fiub" and np.asarray(inv, bool).any():
            x = x.astype(np.float64)
            x[np.asarray(inv, bool)] = np.nan
        return x
    return load


def _master_loader(mdf, gi: int, source: str, label: str):
    def load():
        try:
            return np.asarray(mdf.get_master(gi), dtype=np.float64)
        except MemoryError:
            raise
        except Exception as exc:
            raise IngestError(f"{source}: the time channel of {label} cannot be read "
                              f"({_first_line(exc)}); the file may be truncated") from None
    return load


def _describe(mdf, source: str, start, findings: list):
    channels, bases = [], {}
    for gi, grp in enumerate(mdf.groups):
        name = _group_name(grp, gi)
        label = f"channel group {gi}" + ("" if name == f"group {gi}" else f" ({name!r})")
        chs = grp.channels
        master = mdf.masters_db.get(gi)
        if master is None:
            findings.append(QualityFinding("other", f"{source}: {label} has no master (time) channel; "
                                           f"its {len(chs)} channel(s) are not used", severity="info"))
            continue
        sync = getattr(chs[master], "sync_type", _SYNC_TIME)
        if sync != _SYNC_TIME:
            findings.append(QualityFinding(
                "other", f"{source}: the master channel of {label} is not time (sync type {sync}: "
                f"angle, distance or index); its channels are not used", severity="info"))
            continue
        key = f"g{gi}"
        bases[key] = TimeBase(key, label, start,
                              _master_loader(mdf, gi, source, label))
        for ci, ch in enumerate(chs):
            if ci == master:
                continue
            cname = str(ch.name)
            aliases = tuple(str(a) for a in (getattr(ch, "display_names", None) or {}) if str(a) != cname)
            channels.append(DaqChannel(name=cname, group=name, base=key, unit=_unit(ch),
                                       comment=str(getattr(ch, "comment", "") or ""),
                                       load=_loader(mdf, gi, ci, source, cname), aliases=aliases))
    return channels, bases


def _metadata(mdf) -> dict:
    h = mdf.header
    props = dict(getattr(h, "_common_properties", {}) or {})
    md = file_metadata({k: v for k, v in props.items() if k not in ("author", "project", "subject",
                                                                   "department")}, prefix="mdf_")
    for key in ("author", "project", "subject", "department", "description"):
        v = getattr(h, key, None) if key != "description" else getattr(h, "description", None)
        if v and str(v).strip():
            md[f"mdf_{key}"] = str(v).strip()
    return md


def read_mdf_log(path, options: ReadOptions | None = None):
    """Read an MDF 3/4 file into a :class:`Recording` (or a GpsLog if it holds only GPS).

    Parameters
    ----------
    path : path
        The ``.mf4``/``.mdf``/``.dat`` file.
    options : ReadOptions, optional
        ``channel_map`` keys may be channel names, ``"<group>/<name>"`` or display names.

    Returns
    -------
    Recording or GpsLog

    Raises
    ------
    IngestError
        Unreadable or truncated file, a mapped channel with a non-acceleration
        unit, non-numeric samples, bad time stamps.
    ChannelError
        No acceleration or GPS channel recognised.
    """
    options = options or ReadOptions()
    path = Path(path)
    source = str(path)
    lib_findings: list = []
    with library_log_findings("asammdf", source, lib_findings):
        out = _read(path, options, source)
    return out.with_quality(*lib_findings) if lib_findings and hasattr(out, "with_quality") else out


def _read(path: Path, options: ReadOptions, source: str):
    with tempfile.TemporaryDirectory(prefix="carsway-mdf-", ignore_cleanup_errors=True) as scratch:
        return _read_open(path, options, source, scratch)


def _read_open(path: Path, options: ReadOptions, source: str, scratch: str):
    mdf = _open(path, scratch)
    try:
        findings: list = []
        start = _start_utc(mdf, source, findings)
        channels, bases = _describe(mdf, source, start, findings)
        if not channels:
            raise IngestError(f"{source}: the MDF file has no data channels with a time master")
        return recording_from_daq(
            channels, bases, source=source, options=options, reader="mdf", metadata=_metadata(mdf),
            findings=tuple(findings),
            history=(f"MDF {mdf.version}: {len(mdf.groups)} channel group(s), read group-wise "
                     f"(only the channels used)",),
        )
    finally:
        try:
            mdf.close()
        except Exception:  # closing a half-read file must not hide the real error
            pass


READER = register(Reader(
    name="mdf",
    description="ASAM MDF 3/4 measurement file (asammdf; channel names/units from the file)",
    kind="both",
    suffixes=(".mf4", ".mdf", ".mf3", ".dat"),
    sniff=sniff_mdf,
    read=read_mdf_log,
    priority=60,
))
