"""`anisocov view DIR` of a sweep or compare directory (issue 15; docs/view.md): the covered
fraction over time per configuration (per policy for a compare), median line and
inter-quartile band over the seeds, with the coverage-time bound (`anisocov.study.bound`), linked to
a table with one row per configuration: selecting rows highlights their bands.

Data preparation (`sweep_view_data`, pandas and NumPy) is apart from the page
(`sweep_document`, Bokeh, imported lazily), as in the replay.
"""

from __future__ import annotations

import json
import logging
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..model.geometry import FloatArray
from .drawing import AGENT_COLOURS
from .pages import bokeh, html_page, html_text, write_html_atomic

log = logging.getLogger("anisocov.view.replay")

MAX_BOUND_CONFIGS = 24
"""The bound is computed for at most this many configurations (one set-up each)."""
FRACTIONS = (0.5, 0.9, 0.99)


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


def quantile_band(wide: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(q25, median, q75) over the columns (runs) of a (T, S) array, ignoring NaN; NaN rows
    where no run has a value."""
    w = np.asarray(wide, dtype=float)
    out = np.full((3, w.shape[0]), np.nan)
    has = np.isfinite(w).any(axis=1)
    if has.any():
        out[:, has] = np.nanquantile(w[has], [0.25, 0.5, 0.75], axis=1)
    return out[0], out[1], out[2]


def _median(values: Any) -> float:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if v.size else math.nan


def _times_median(values: Any) -> float:
    """Median T(f) over the ok runs, a run that never reached f counting as +inf."""
    v = np.asarray(values, dtype=float)
    v = np.where(np.isnan(v), np.inf, v)
    return float(np.median(v)) if v.size else math.nan


def _bounds(plan: dict[str, Any], configs: list[int]) -> tuple[list[Any], str]:
    """The CoverageBound of each configuration's first seed (None where it cannot be had) and a
    note on what was not computed."""
    from ..config.scenario import scenario_from_dict
    from ..config.sweep_spec import parse_sweep
    from ..study.bound import bound_for
    from ..study.sweep import make_plan
    from ..world.setup import build_setup

    if len(configs) > MAX_BOUND_CONFIGS:
        return [], f"no bound drawn: more than {MAX_BOUND_CONFIGS} configurations"
    try:
        spec = parse_sweep({**plan["spec"], "base": plan.get("base", plan["spec"].get("base"))})
        remade = make_plan(spec)
    except Exception as err:  # the base scenario moved or changed since the sweep ran
        return [], f"no bound drawn: the sweep's scenarios cannot be rebuilt ({err})"
    planned = {r["run_id"] for r in plan.get("runs", [])}
    if not {r for r, _, _ in remade.runs} <= planned:
        return [], "no bound drawn: the base scenario changed since the sweep ran"
    seeds = list(spec.seeds)
    out: list[Any] = []
    cache: dict[str, Any] = {}
    for c in configs:
        text = json.dumps(remade.scenarios[c], sort_keys=True, default=str)
        if text not in cache:
            try:
                scn = scenario_from_dict(remade.scenarios[c])
                cache[text] = bound_for(build_setup(scn, int(seeds[0])))
            except Exception as err:
                log.warning("no bound for configuration %d: %s", c, err)
                cache[text] = None
        out.append(cache[text])
    return out, ""


def sweep_view_data(out: str | os.PathLike[str], with_bound: bool = True) -> SweepViewData:
    """The page's data of a sweep or compare directory (sweep.json, results.parquet,
    curves.parquet; compare_runs.parquet for a compare's eta)."""
    import pandas as pd

    from ..io.sweep_store import describe_configuration, load_sweep_dir

    where = Path(out)
    plan, table, curves = load_sweep_dir(where)
    keys: list[str] = plan["keys"]
    configs: list[dict[str, Any]] = plan["configurations"]
    compare_meta: dict[str, Any] = {}
    if (where / "compare.json").is_file():
        try:
            compare_meta = json.loads((where / "compare.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            compare_meta = {}
    is_compare = keys == ["policy.name"]
    labels = [
        str(cfg["policy.name"]) if is_compare else describe_configuration(keys, cfg)
        for cfg in configs
    ]
    runs = table
    if is_compare and (where / "compare_runs.parquet").is_file():
        try:
            runs = pd.read_parquet(where / "compare_runs.parquet")
        except Exception:  # unreadable: the plain table, without eta
            runs = table
    config_of = dict(zip(table["run_id"], table["config"], strict=True))
    curves = curves.assign(config=curves["run_id"].map(config_of))
    bands: list[Band] = []
    rows: dict[str, list[Any]] = {k: [] for k in (
        "label", "runs", "ok", "failed", "t50", "t90", "t99", "cov50", "final", "dmin",
        "t_lb90", "eta90")}  # fmt: skip
    present = [c for c in range(len(configs)) if (table["config"] == c).any()]
    bounds, note = _bounds(plan, present) if with_bound else ([], "no bound requested")
    for j, c in enumerate(present):
        sub = curves[curves["config"] == c]
        if sub.empty:
            t = np.zeros(0)
            lo = med = hi = np.zeros(0)
            n = 0
        else:
            wide = sub.pivot_table(index="time", columns="run_id", values="covered_fraction")
            t = wide.index.to_numpy(dtype=float)
            lo, med, hi = quantile_band(wide.to_numpy(dtype=float))
            n = int(wide.shape[1])
        bands.append(Band(labels[c], t, lo, med, hi, n))
        rsub = runs[runs["config"] == c]
        ok = rsub[rsub["status"] == "ok"]
        rows["label"].append(labels[c])
        rows["runs"].append(len(rsub))
        rows["ok"].append(len(ok))
        rows["failed"].append(int((rsub["status"] == "failed").sum()))
        for f, col in zip(FRACTIONS, ("t50", "t90", "t99"), strict=True):
            name = f"time_to_{f:g}"
            rows[col].append(_times_median(ok[name]) if name in ok else math.nan)
        rows["cov50"].append(_median(ok["coverage_at_50"]) if "coverage_at_50" in ok else math.nan)
        rows["final"].append(
            _median(ok["coverage_fraction"]) if "coverage_fraction" in ok else math.nan
        )
        d = ok["min_pair_distance"].astype(float) if "min_pair_distance" in ok else []
        rows["dmin"].append(float(np.nanmin(d)) if len(d) and np.isfinite(d).any() else math.nan)
        b = bounds[j] if j < len(bounds) else None
        t_lb = float(b.t_lb(0.9)) if b is not None else math.nan
        rows["t_lb90"].append(t_lb)
        if "eta_0.9" in ok:
            rows["eta90"].append(_median(ok["eta_0.9"]))
        elif b is not None and "time_to_0.9" in ok:
            tf = np.asarray(ok["time_to_0.9"], dtype=float)
            rows["eta90"].append(_median(np.where(np.isnan(tf), 0.0, t_lb / tf)))
        else:
            rows["eta90"].append(math.nan)
    found = [b for b in bounds if b is not None]
    bound = None
    if found:
        fr = np.linspace(0.0, 1.0, 401)
        bound = (np.min([np.asarray(b.t_lb(fr), dtype=float) for b in found], axis=0), fr)
    elif not note:
        note = "no bound drawn: none of the configurations' set-ups gave one"
    columns = [
        ("label", "policy" if is_compare else "configuration"),
        ("runs", "runs"), ("ok", "ok"), ("failed", "failed"),
        ("t50", "T(50 %) [s]"), ("t90", "T(90 %) [s]"), ("t99", "T(99 %) [s]"),
        ("cov50", "covered at 50 s"), ("final", "covered at the end"),
        ("dmin", "min pair distance [m]"), ("t_lb90", "T_lb(90 %) [s]"), ("eta90", "η(90 %)"),
    ]  # fmt: skip
    base = plan.get("spec", {}).get("base", plan.get("base", "?"))
    what = "compare" if is_compare else "sweep"
    return SweepViewData(
        title=f"anisocov {what}: {Path(str(base)).name}, {len(present)} "
        f"{'policies' if is_compare else 'configurations'}, {len(table)} runs",
        kind=what,
        bands=bands,
        table=rows,
        columns=columns,
        bound=bound,
        bound_note=note,
        meta=compare_meta,
    )


def _finite(values: list[Any]) -> list[Any]:
    """NaN and inf as None (JSON null, an empty table cell); 'never' for +inf is the title's
    business."""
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
        if k not in ("label", "runs", "ok", "failed") else TableColumn(field=k,
                                                                       title=html_text(title))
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
        "their bands; click a legend entry to hide it. T(f): median over the seeds of the first "
        "time f of D is covered (empty: never, by half the runs or more).</p>",
        width=1100, name="header",
    )  # fmt: skip
    return column(head, p, table)


def write_sweep_view(out: str | os.PathLike[str], path: str | os.PathLike[str]) -> Path:
    """Write the page of the sweep or compare directory `out` to `path`; returns the path."""
    data = sweep_view_data(out)
    return write_html_atomic(path, html_page(sweep_document(data), data.title))
