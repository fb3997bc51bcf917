"""Files of a simulated run: ``log.parquet``, ``gps.csv``, ``states.parquet`` (layout in docs/model.md)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd

from carsway import __version__
from carsway.outputs import prepare_output_dir, write_bytes_atomic, write_parquet_atomic

#: Parquet key-value metadata key of carsway's own logs.
METADATA_KEY = b"carsway"
#: Nominal UTC date of simulation time 0.  Both ``log.parquet`` (metadata ``start_time_utc``) and
#: ``gps.csv`` (column ``time_utc``) carry it, so ``carsway analyze`` aligns them on the common
#: clock instead of warning about an unknown offset.
SIMULATION_EPOCH_UTC = pd.Timestamp("2026-01-01T00:00:00Z")


def log_metadata(result) -> dict:
    """The JSON stored under ``b"carsway"`` in ``log.parquet``."""
    md = result.metadata
    return {
        "vehicle": result.vehicles[0], "fs_hz": result.fs_hz, "source": "carsway simulate",
        "start_time_utc": (SIMULATION_EPOCH_UTC + pd.to_timedelta(float(result.time_s[0]) if len(result.time_s) else 0.0,
                                                                  unit="s")).isoformat(),
        "carsway_version": __version__, "accel_unit": "m/s^2", "time_column": "time_s",
        "channels": list(result.accelerations), "dofs": md.get("dofs"), "dt_s": md.get("dt_s"),
        "track": md.get("track"), "seed": md.get("seed"), "level_factor": md.get("level_factor"),
        "gravity_projection": md.get("gravity_projection"), "sensors": md.get("sensors"),
        "speed_mps": {"min": float(np.min(result.speed_mps)), "max": float(np.max(result.speed_mps))},
        "summary": md.get("summary"),
    }


def write_simulation_log(result, out_dir, force: bool = False, latitude0_deg: float = 30.0,
                         longitude0_deg: float = 114.0) -> dict:
    """Write the three files atomically into a carsway-owned folder; return their paths."""
    import pyarrow as pa

    out = prepare_output_dir(out_dir, force=force)
    log = pd.DataFrame({"time_s": np.asarray(result.time_s, dtype="float64"),
                        **{k: np.asarray(v, dtype="float64") for k, v in result.accelerations.items()}})
    table = pa.Table.from_pandas(log, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta[METADATA_KEY] = json.dumps(log_metadata(result)).encode("utf-8")
    table = table.replace_schema_metadata(meta)
    paths = {"log": out / "log.parquet", "gps": out / "gps.csv", "states": out / "states.parquet"}
    write_parquet_atomic(paths["log"], table)
    gps = result.gps_frame(0, latitude0_deg, longitude0_deg)
    t_utc = SIMULATION_EPOCH_UTC + pd.to_timedelta(gps.pop("time_s").to_numpy(), unit="s")  # simulation clock
    gps.insert(0, "time_utc", t_utc.strftime("%Y-%m-%dT%H:%M:%S.%fZ"))
    write_bytes_atomic(paths["gps"], gps.to_csv(index=False, float_format="%.8f").encode("utf-8"))
    write_parquet_atomic(paths["states"], result.states_frame(0))
    return paths
