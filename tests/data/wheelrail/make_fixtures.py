"""Regenerate the wheel-rail test fixtures from carsway's own presets.

    .venv/bin/python tests/data/wheelrail/make_fixtures.py

Writes, next to this script:

* ``worn_s1002.csv``: the synthetic hollow-worn S1002 (``worn_s1002_profile()``
  with its defaults: straight 1:40 tread over s = -26..40 mm, flange face thinned
  2 mm), plain two-column CSV in mm (carsway wheel convention);
* ``s1002_miniprof.whl`` and ``60e1_miniprof.ban``: the S1002 and 60E1 presets
  written in the MiniProf export layout (Key=Value header, ColumnDef=X,Y, blank
  line, X<TAB>Y rows, a few rows flagged with a leading '"'), every 0.25 mm.
"""

from __future__ import annotations

from pathlib import Path


from carsway.model.wheelrail.presets import rail_60e1_profile, s1002_profile, worn_s1002_profile

HERE = Path(__file__).parent


def _miniprof(path: Path, y_mm, z_mm, kind: str) -> None:
    head = [f"Filename={path.name}", "ProgramName=carsway make_fixtures.py", f"MPTypeNo={'1' if kind == 'wheel' else '299'}",
            f"XYPoints={len(y_mm)}", "XOffset=0.0000", "YOffset=0.0000", "Chars=Win", "ColumnDef=X,Y", ""]
    rows = []
    for i, (a, b) in enumerate(zip(y_mm, z_mm)):
        flag = '"' if i < 3 or i >= len(y_mm) - 3 else " "
        rows.append(f"{flag}{a: .7E}\t{b:.7E}")
    path.write_text("\n".join(head + rows) + "\n", encoding="utf-8")


def main() -> None:
    worn = worn_s1002_profile()
    worn.write_csv(HERE / "worn_s1002.csv",
                   comment="synthetic hollow-worn S1002 (carsway worn_s1002_profile defaults); "
                           "lateral from the flange back, vertical positive down [mm]")
    w = s1002_profile(step_mm=0.25)
    _miniprof(HERE / "s1002_miniprof.whl", w.y_m * 1e3, w.z_m * 1e3, "wheel")
    r = rail_60e1_profile(step_mm=0.25)
    # MiniProf rail exports run from the gauge side to the field side
    _miniprof(HERE / "60e1_miniprof.ban", r.y_m[::-1] * 1e3, r.z_m[::-1] * 1e3, "rail")


if __name__ == "__main__":
    main()
