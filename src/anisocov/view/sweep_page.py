"""The page of a sweep or compare directory (`anisocov view DIR`, issue 15; docs/view.md): the
covered fraction over time per configuration (per policy for a compare), median line and
inter-quartile band over the seeds, with the coverage-time bound, linked to a table with one row
per configuration: selecting rows highlights their bands.

This module draws what it is given (`SweepViewData`, Bokeh imported lazily); the study layer
builds that data from the directory, bound included (`anisocov.study.sweep_view`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..model.geometry import FloatArray
from .drawing import AGENT_COLOURS
from .pages import bokeh, html_page, html_text, write_html_atomic


@dataclass(frozen=True)
class Band:
    """One configuration's covered-fraction curves over its seeds: t (T,) [s], the 25/50/75 %
    quantiles (T,) over the n ok runs (NaN where no run has a sample)."""

    label: str
    t: FloatArray
    q25: FloatArray
    median: FloatArray
    q75: FloatArray
    n: int


@dataclass(frozen=True)
class SweepViewData:
    """What the sweep page shows: one band and one table row per configuration (`table`:
    column name -> values, `columns`: (name, title) in table order), the bound's curve
    (t_lb(f), f) or None with a note saying why."""

    title: str
    kind: str
    bands: list[Band]
    table: dict[str, list[Any]]
    columns: list[tuple[str, str]]
    bound: tuple[FloatArray, FloatArray] | None
    bound_note: str = ""
    meta: dict[str, Any] = field(default_factory=dict)


def _finite(values: list[Any]) -> list[Any]:
    """NaN and inf as None (JSON null, an empty table cell); a time's 'never' is in its text
    column (`io.statistics.time_cell`, made by the study layer)."""
    return [None if isinstance(v, float) and not math.isfinite(v) else v for v in values]


_SELECT_JS = """
const sel = new Set(table_src.selected.indices);
for (let i = 0; i < lines.length; i++) {
  const on = sel.size === 0 || sel.has(i);
  lines[i].glyph.line_alpha = on ? 1.0 : 0.15;
  lines[i].glyph.line_width = sel.has(i) ? 3.0 : 1.6;
  areas[i].glyph.fill_alpha = on ? 0.2 : 0.03;
}
"""


def sweep_document(data: SweepViewData) -> Any:
    """The sweep/compare page as a Bokeh layout."""
    bk = bokeh()
    column, figure, ColumnDataSource, CustomJS = (
        bk.column,
        bk.figure,
        bk.ColumnDataSource,
        bk.CustomJS,
    )
    DataTable, Div, HoverTool, NumberFormatter = (
        bk.DataTable,
        bk.Div,
        bk.HoverTool,
        bk.NumberFormatter,
    )
    Range1d, TableColumn = bk.Range1d, bk.TableColumn

    t_max = max((float(b.t[-1]) for b in data.bands if b.t.size), default=1.0)
    p = figure(
        title="Covered fraction of D: median and inter-quartile band over the seeds",
        width=900, height=440, x_axis_label="time t [s]",
        y_axis_label="covered fraction of D [%]", x_range=Range1d(0.0, max(t_max, 1e-9)),
        y_range=Range1d(0.0, 101.0), tools="pan,wheel_zoom,box_zoom,reset,save",
        active_scroll=None, name="bands",
    )  # fmt: skip
    lines, areas = [], []
    for j, b in enumerate(data.bands):
        col = AGENT_COLOURS[j % len(AGENT_COLOURS)]
        src = ColumnDataSource({"t": b.t, "lo": 100 * b.q25, "med": 100 * b.median,
                                "hi": 100 * b.q75, "label": [b.label] * b.t.size})  # fmt: skip
        areas.append(p.varea(x="t", y1="lo", y2="hi", source=src, fill_color=col, fill_alpha=0.2))
        lines.append(p.line(x="t", y="med", source=src, line_color=col, line_width=1.6,
                            legend_label=f"{b.label} (n = {b.n})", name=f"band_{j}"))  # fmt: skip
    p.add_tools(HoverTool(renderers=lines, tooltips=[("", "@label"), ("t", "@t{0.0} s"),
                                                      ("median", "@med{0.00} %"),
                                                      ("IQR", "@lo{0.00} – @hi{0.00} %")],
                          mode="vline"))  # fmt: skip
    if data.bound is not None:
        tb, fb = data.bound
        keep = tb <= t_max
        p.line(tb[keep], 100 * fb[keep], line_color="black", line_dash="dashed", line_width=1.3,
               legend_label="bound: T_lb(f) = t (no policy covers more)")  # fmt: skip
    if p.legend:
        p.legend.location = "bottom_right"
        p.legend.click_policy = "hide"
        p.legend.label_text_font_size = "8pt"
    table_src = ColumnDataSource(
        {k: _finite(v) for k, v in data.table.items()}, name="table_source"
    )
    # a column's title is raw HTML in BokehJS's grid (its cells and tooltips are text)
    cols = [
        TableColumn(field=k, title=html_text(title),
                    formatter=NumberFormatter(format="0.000" if k in ("cov50", "final", "eta90")
                                              else "0.00"))
        if k not in ("label", "runs", "ok", "failed") and not k.endswith("_text")
        else TableColumn(field=k, title=html_text(title))
        for k, title in data.columns
    ]  # fmt: skip
    table = DataTable(source=table_src, columns=cols, width=1100, height=36 + 28 * len(data.bands),
                      index_position=None, selectable="checkbox", name="table")  # fmt: skip
    table_src.selected.js_on_change("indices", CustomJS(
        args=dict(table_src=table_src, lines=lines, areas=areas), code=_SELECT_JS))  # fmt: skip
    note = data.bound_note or (
        "Dashed: the coverage-time bound of docs/bound.md (least over the set-ups): no strategy "
        "covers a fraction f before T_lb(f)."
    )
    head = Div(
        text=f"<h3 style='margin:4px 0'>{html_text(data.title)}</h3>"
        f"<p style='margin:0;font-size:12px'>{html_text(note)} Select table rows to highlight "
        "their bands; click a legend entry to hide it. T(f): median (inter-quartile range) over "
        "the seeds of the first time f of D is covered, a run that never got there later than "
        "every time: 'never (k of n)' when more than half never did.</p>",
        width=1100, name="header",
    )  # fmt: skip
    return column(head, p, table)


def write_sweep_page(data: SweepViewData, path: str | os.PathLike[str]) -> Path:
    """Write the page of `data` (`anisocov.study.sweep_view.sweep_view_data`) to `path`,
    atomically; returns the path."""
    return write_html_atomic(path, html_page(sweep_document(data), data.title))
