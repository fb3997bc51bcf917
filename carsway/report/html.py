"""Self-contained HTML reports and PNG figures shared by every carsway report.

Figures are :class:`matplotlib.figure.Figure` objects rendered with the Agg
canvas (no pyplot state).  The HTML embeds every image as a base64 data URI
and every table as an HTML ``<table>``; all text from logs is escaped.
"""

from __future__ import annotations

import base64
import html
import io
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from carsway.outputs import write_bytes_atomic, write_text_atomic

SPERLING_LIMIT = 2.5  # GB/T 5599-2019 "excellent" limit for passenger cars, drawn on every plot


def new_figure(width_in: float = 10.0, height_in: float = 4.0, nrows: int = 1, ncols: int = 1, **kw):
    """A Figure with an Agg canvas and its axes (``squeeze`` like pyplot.subplots).

    matplotlib is imported here, on the first figure, not with this module: importing it costs
    0.2-0.4 s, which a run without figures (``--no-figures``, ``--json``) should not pay.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, **kw)
    return fig, axes


def figure_png(fig, dpi: int = 110) -> bytes:
    """PNG bytes of ``fig``."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


#: Control characters (C0 but tab/newline/CR, DEL, C1) and bidirectional overrides, which
#: HTML must not carry raw (parse errors; text-direction spoofing): shown as visible escapes.
_INVISIBLE = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]")


def _visible(match) -> str:
    c = ord(match.group())
    return f"\\x{c:02x}" if c < 0x100 else f"\\u{c:04x}"


def esc(text) -> str:
    """HTML-escape anything (None becomes an em dash; control characters become ``\\xNN``)."""
    if text is None:
        return "&mdash;"
    return html.escape(_INVISIBLE.sub(_visible, str(text)), quote=True)


def envelope(t, x, n_bins: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """A long trace reduced to its minimum and maximum in each of ``n_bins`` time bins, for plotting.

    A line of 180,000 points (one hour at 50 Hz) costs matplotlib 1.5 s to draw and looks the same
    as the band between each pixel column's extremes: the figures are 1,100 pixels wide, so 2,000
    bins draw the same picture in 0.1 s.  Within a bin the minimum and maximum keep their time
    order; a bin that touches a non-finite sample is NaN (the line breaks at a gap, as it did
    before).  Traces of at most ``4 n_bins`` points are returned unchanged.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if x.size <= 4 * n_bins:
        return t, x
    m = -(-x.size // n_bins)  # samples per bin; the last bin is padded
    n_bins = -(-x.size // m)
    n = n_bins * m
    bad = np.ones(n, dtype=bool)
    bad[:x.size] = ~np.isfinite(x)
    lo_src = np.full(n, np.inf)
    lo_src[:x.size] = np.where(bad[:x.size], np.inf, x)
    hi_src = np.where(np.isinf(lo_src), -np.inf, lo_src)
    base = np.arange(n_bins) * m
    i_lo = base + np.argmin(lo_src.reshape(n_bins, m), axis=1)
    i_hi = base + np.argmax(hi_src.reshape(n_bins, m), axis=1)
    # a padded bin position beyond the trace only occurs in a bin that is NaN anyway
    first = np.minimum(np.minimum(i_lo, i_hi), x.size - 1)
    second = np.minimum(np.maximum(i_lo, i_hi), x.size - 1)
    tt = np.column_stack((t[first], t[second])).ravel()
    xx = np.column_stack((x[first], x[second])).ravel()
    gap = bad.reshape(n_bins, m)
    gap_bin = gap.any(axis=1)
    # the padding of the last bin is not a gap
    pad = n - x.size
    if pad:
        gap_bin[-1] = bool(gap[-1, : m - pad].any())
    xx[np.repeat(gap_bin, 2)] = np.nan
    return tt, xx


def fmt(value, digits: int = 3) -> str:
    """A number for a table: fixed significant digits, NaN/None as a dash."""
    if value is None:
        return "&mdash;"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int,)) and not isinstance(value, bool):
        return str(value)
    try:
        v = float(value)
    except (TypeError, ValueError):
        return esc(value)
    if not math.isfinite(v):
        return "&mdash;"
    if v == 0:
        return "0"
    if abs(v) >= 1e5 or abs(v) < 1e-3:
        return f"{v:.{digits}g}"
    decimals = max(0, digits - 1 - int(math.floor(math.log10(abs(v)))))
    return f"{v:.{decimals}f}"


@dataclass
class Section:
    """One report section: a heading, paragraphs, figures and tables, in order."""

    title: str
    parts: list = field(default_factory=list)

    def text(self, paragraph: str) -> "Section":
        self.parts.append(("p", paragraph))
        return self

    def bullets(self, items) -> "Section":
        self.parts.append(("ul", list(items)))
        return self

    def figure(self, name: str, png: bytes, caption: str) -> "Section":
        self.parts.append(("fig", (name, png, caption)))
        return self

    def table(self, header, rows, caption: str = "", classes=None) -> "Section":
        """Rows of already formatted cells (strings are escaped unless marked safe by fmt)."""
        self.parts.append(("table", (list(header), [list(r) for r in rows], caption, classes)))
        return self


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#1b1f23;line-height:1.45}
h1{font-size:1.6em;margin-bottom:.2em}h2{font-size:1.25em;border-bottom:1px solid #d0d7de;padding-bottom:.2em;margin-top:1.8em}
.meta{color:#57606a;font-size:.92em}
figure{margin:1em 0}figure img{max-width:100%;border:1px solid #eaeef2}figcaption{color:#57606a;font-size:.9em}
table{border-collapse:collapse;margin:.6em 0;font-size:.88em}th,td{border:1px solid #d0d7de;padding:.25em .55em;text-align:right}
th{background:#f6f8fa}td.l,th.l{text-align:left}caption{caption-side:bottom;color:#57606a;font-size:.85em;text-align:left}
.better{background:#dafbe1}.worse{background:#ffebe9}.nodiff{background:#f6f8fa}.missing{color:#8c959f}
.finding{padding:.4em .8em;border-left:4px solid #0969da;background:#f6f8fa;margin:.4em 0}
.warn{border-left-color:#bf8700}.bad{border-left-color:#cf222e}
"""


def render_page(title: str, subtitle: str, sections: list[Section]) -> str:
    """The whole HTML document."""
    out = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{esc(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{esc(title)}</h1>",
        f'<p class="meta">{esc(subtitle)}</p>',
    ]
    for sec in sections:
        out.append(f"<h2>{esc(sec.title)}</h2>")
        for kind, item in sec.parts:
            if kind == "p":
                out.append(f"<p>{esc(item)}</p>")
            elif kind == "ul":
                out.append("<ul>" + "".join(f"<li>{esc(i)}</li>" for i in item) + "</ul>")
            elif kind == "fig":
                name, png, caption = item
                uri = base64.b64encode(png).decode("ascii")
                out.append(
                    f'<figure><img alt="{esc(caption)}" data-name="{esc(name)}" '
                    f'src="data:image/png;base64,{uri}"><figcaption>{esc(caption)}</figcaption></figure>'
                )
            elif kind == "table":
                header, rows, caption, classes = item
                out.append(_table(header, rows, caption, classes))
    out.append("</body></html>")
    return "\n".join(out)


class Safe(str):
    """A table cell that is already HTML (numbers from :func:`fmt`)."""


def _cell(value) -> str:
    if isinstance(value, Safe):
        return str(value)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return fmt(value)
    return esc(value)


def _table(header, rows, caption, classes) -> str:
    h = "".join(f'<th class="{"l" if i == 0 else ""}">{esc(c)}</th>' for i, c in enumerate(header))
    body = []
    for j, r in enumerate(rows):
        cls = f' class="{esc(classes[j])}"' if classes and classes[j] else ""
        cells = "".join(f'<td class="{"l" if i == 0 else ""}">{_cell(c)}</td>' for i, c in enumerate(r))
        body.append(f"<tr{cls}>{cells}</tr>")
    cap = f"<caption>{esc(caption)}</caption>" if caption else ""
    return f"<table>{cap}<thead><tr>{h}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def write_report(out_dir: Path | str, name: str, title: str, subtitle: str, sections: list[Section]) -> Path:
    """Write every figure as ``<out>/<figure name>.png`` and the page as ``<out>/<name>``."""
    out = Path(out_dir)
    for sec in sections:
        for kind, item in sec.parts:
            if kind == "fig":
                write_bytes_atomic(out / f"{item[0]}.png", item[1])
    return write_text_atomic(out / name, render_page(title, subtitle, sections))
