"""`anisocov sweep-report DIR`: aggregate figures and a markdown table of a sweep.

Reads DIR/sweep.json, results.parquet and curves.parquet (rebuilt from DIR/runs/ if missing
or unreadable) and writes into DIR/report/:

- covered_fraction_bands.png: covered fraction over time, median and inter-quartile band over
  the seeds, one line per configuration;
- time_to_90_99.png: time to 90 % and 99 % covered against each varied parameter (median and
  inter-quartile range over the seeds, one series per value of the other parameters);
- min_distance.png: minimum pair distance of every run per configuration, with r;
- report.md: one table row per configuration, the figures, and the failed runs.

matplotlib is imported lazily, on Agg canvases of their own (`view.drawing.Offscreen`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ..config.sweep_spec import SweepError
from ..io.atomic import write_atomic
from ..io.statistics import pad_stopped_curves, stopped_on_covered, time_cell, time_summary
from ..io.sweep_store import describe_configuration, load_sweep_dir
from ..view.drawing import Offscreen

REPORT_DIR = "report"
LEVELS = (("0.9", "90 %"), ("0.99", "99 %"))


def _colors(n: int) -> list[Any]:
    plt = Offscreen
    cmap = plt.get_cmap("tab10" if n <= 10 else "tab20")
    return [cmap(i % cmap.N) for i in range(n)]


_LINESTYLES = ("-", "--", ":", "-.")


def _styles(plan: dict[str, Any]) -> list[tuple[Any, str]]:
    """(colour, line style) per configuration: with two or more varied keys and at most four
    values of the last one, the colour follows the other keys and the style the last key."""
    keys: list[str] = plan["keys"]
    configs: list[dict[str, Any]] = plan["configurations"]
    if len(keys) >= 2:
        last = list(dict.fromkeys(cfg[keys[-1]] for cfg in configs))
        heads = list(dict.fromkeys(tuple(cfg[k] for k in keys[:-1]) for cfg in configs))
        if len(last) <= len(_LINESTYLES):
            colors = _colors(len(heads))
            return [
                (
                    colors[heads.index(tuple(cfg[k] for k in keys[:-1]))],
                    _LINESTYLES[last.index(cfg[keys[-1]])],
                )
                for cfg in configs
            ]
    return [(c, "-") for c in _colors(len(configs))]


def _q(values: Any, q: float) -> float:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(np.quantile(v, q)) if v.size else float("nan")


def _fmt(x: float, digits: int = 1) -> str:
    return "–" if not np.isfinite(x) else f"{x:.{digits}f}"


def _col(table: Any, name: str) -> Any:
    """A numeric column (all NaN when the sweep has no such column, e.g. every run failed)."""
    if name in table:
        return table[name].astype(float)
    return np.full(len(table), np.nan)


def _bands(plan: dict[str, Any], table: Any, curves: Any, labels: list[str], path: Path) -> Path:
    plt = Offscreen
    fig, ax = plt.subplots(figsize=(7.5, 4.2), layout="constrained")
    styles = _styles(plan)
    config_of = dict(zip(table["run_id"], table["config"], strict=True))
    curves = curves.assign(config=curves["run_id"].map(config_of))
    stopped = set(table.loc[stopped_on_covered(table), "run_id"])
    all_times = np.unique(curves["time"].to_numpy(dtype=float))
    t_end = 0.0
    for c, label in enumerate(labels):
        sub = curves[curves["config"] == c]
        if sub.empty:
            continue
        wide = sub.pivot_table(index="time", columns="run_id", values="covered_fraction")
        if stopped:  # a stopped run holds its last value, up to the sweep's last time
            wide = wide.reindex(np.union1d(wide.index.to_numpy(dtype=float), all_times))
        held = [r in stopped for r in wide.columns]
        w, keep = pad_stopped_curves(wide.to_numpy(dtype=float), held)
        t, vals = wide.index.to_numpy(dtype=float)[keep], 100.0 * w[keep]
        lo, med, hi = (np.nanquantile(vals, q, axis=1) for q in (0.25, 0.5, 0.75))
        color, style = styles[c]
        ax.fill_between(t, lo, hi, color=color, alpha=0.18, linewidth=0)
        ax.plot(t, med, color=color, ls=style, lw=1.6, label=f"{label} (n = {wide.shape[1]})")
        full = np.flatnonzero(lo >= np.nanmax(lo) - 1e-9)
        t_end = max(t_end, float(t[full[0]]) if full.size else float(t[-1]))
    if t_end > 0:
        t_max = float(curves["time"].max())
        ax.set_xlim(0, min(t_max, 1.15 * t_end + 1.0))
    ax.set_ylim(0, 101)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("covered fraction of D [%]")
    ax.set_title("Covered fraction: median and inter-quartile band over seeds", fontsize=11)
    ax.grid(alpha=0.3)
    if labels:
        ax.legend(fontsize=8, loc="lower right", frameon=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _times(plan: dict[str, Any], table: Any, path: Path) -> Path:
    plt = Offscreen
    keys: list[str] = plan["keys"]
    configs: list[dict[str, Any]] = plan["configurations"]
    axes_keys = keys or [""]
    fig, axes = plt.subplots(
        len(LEVELS),
        len(axes_keys),
        figsize=(3.6 * len(axes_keys) + 1.2, 5.6),
        squeeze=False,
        layout="constrained",
    )
    for col, key in enumerate(axes_keys):
        values = list(dict.fromkeys(cfg[key] for cfg in configs)) if key else [None]
        others = [k for k in keys if k != key]
        groups = list(dict.fromkeys(tuple(cfg[k] for k in others) for cfg in configs))
        colors = _colors(len(groups))
        width = 0.6 / max(1, len(groups))
        for row, (level, text) in enumerate(LEVELS):
            ax = axes[row][col]
            never = 0
            for g, group in enumerate(groups):
                xs, med, lo, hi = [], [], [], []
                for x, value in enumerate(values):
                    sel = [
                        c
                        for c, cfg in enumerate(configs)
                        if (not key or cfg[key] == value) and tuple(cfg[k] for k in others) == group
                    ]
                    rows = table[table["config"].isin(sel) & (table["status"] == "ok")]
                    ts = time_summary(_col(rows, f"time_to_{level}"))
                    never += ts.never
                    if math.isfinite(ts.median):  # a median never is in the title's count
                        xs.append(x + (g - (len(groups) - 1) / 2) * width)
                        med.append(ts.median)
                        lo.append(ts.q25)
                        hi.append(ts.q75)
                med_a = np.array(med)
                hi_a = np.array(hi)
                top = np.isinf(hi_a)  # q75 never: the bar runs to the panel's top, marked ^
                ceiling = max([*med, *hi_a[~top]], default=0.0) * 1.15 + 1.0
                hi_a = np.where(top, ceiling, hi_a)
                if top.any():
                    ax.scatter(np.array(xs)[top], hi_a[top], marker="^", s=18, color=colors[g])
                label = describe_configuration(others, dict(zip(others, group, strict=True)))
                ax.errorbar(
                    xs,
                    med_a,
                    yerr=[med_a - np.array(lo), hi_a - med_a],
                    fmt="o",
                    ms=5,
                    capsize=3,
                    color=colors[g],
                    label=label if others and row == 0 else None,
                )
            ax.set_xticks(range(len(values)))
            ax.set_xticklabels(["all" if v is None else str(v) for v in values])
            ax.set_xlim(-0.5, len(values) - 0.5)
            ax.margins(y=0.15)
            ax.grid(alpha=0.3, axis="y")
            if never:
                runs = "run" if never == 1 else "runs"
                ax.set_title(
                    f"{never} {runs} never reached {text} (later than every time; "
                    "no dot: median never; ^: q75 never)",
                    fontsize=7,
                    loc="left",
                )
            if col == 0:
                ax.set_ylabel(f"time to {text} [s]")
            if row == len(LEVELS) - 1:
                ax.set_xlabel(key or "configuration")
                if others:
                    ax.legend(
                        *axes[0][col].get_legend_handles_labels(),
                        fontsize=7,
                        loc="upper center",
                        bbox_to_anchor=(0.5, -0.22),
                        ncol=min(3, len(groups)),
                        frameon=False,
                    )
    fig.suptitle("Time to cover 90 % and 99 % of D: median and inter-quartile range", fontsize=11)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _min_distance(plan: dict[str, Any], table: Any, labels: list[str], path: Path) -> Path:
    plt = Offscreen
    fig, ax = plt.subplots(figsize=(max(5.0, 1.1 * len(labels) + 2.0), 4.2), layout="constrained")
    colors = [c for c, _ in _styles(plan)]
    rng = np.random.default_rng(0)  # jitter of the dots only
    for c in range(len(labels)):
        rows = table[(table["config"] == c) & (table["status"] == "ok")]
        d = _col(rows, "min_pair_distance")
        d = d[np.isfinite(d)]
        if d.size:
            ax.boxplot(
                d,
                positions=[c],
                widths=0.5,
                showfliers=False,
                medianprops={"color": "black"},
                boxprops={"color": colors[c]},
                whiskerprops={"color": colors[c]},
                capprops={"color": colors[c]},
            )
            ax.scatter(
                c + rng.uniform(-0.15, 0.15, d.size),
                d,
                s=9,
                color=colors[c],
                alpha=0.6,
                zorder=3,
            )
        r = _col(rows, "safety_radius")
        r = r[np.isfinite(r)]
        if r.size:
            ax.hlines(
                r.max(),
                c - 0.35,
                c + 0.35,
                colors="tab:red",
                linestyles="--",
                lw=1.2,
                label="safety radius r" if c == 0 else None,
            )
    ax.set_xticks(range(len(labels)))
    ax.set_xticklabels(
        [lab.replace(", ", "\n") for lab in labels],
        fontsize=8,
        rotation=0 if len(labels) <= 8 else 45,
    )
    ax.set_xlim(-0.6, len(labels) - 0.4)
    ax.margins(y=0.08)
    ax.set_ylabel("minimum pair distance over a run [m]")
    ax.set_title("Closest approach of any two agents, per run", fontsize=11)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8, loc="best")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def report_rows(plan: dict[str, Any], table: Any, labels: list[str]) -> list[dict[str, Any]]:
    """One dict per configuration: counts and medians (the markdown table's numbers); t90 and
    t99 are `io.statistics.TimeSummary`s (never later than every time)."""
    n_planned = np.bincount([r["config"] for r in plan["runs"]], minlength=len(labels))
    rows = []
    for c, label in enumerate(labels):
        sub = table[table["config"] == c]
        ok = sub[sub["status"] == "ok"]
        dmin = _col(ok, "min_pair_distance")
        rows.append(
            {
                "configuration": label,
                "planned": int(n_planned[c]),
                "runs": len(sub),
                "failed": int((sub["status"] == "failed").sum()),
                "covered_end": 100 * _q(_col(ok, "coverage_fraction"), 0.5),
                "t90": time_summary(_col(ok, "time_to_0.9")),
                "t99": time_summary(_col(ok, "time_to_0.99")),
                "dmin_min": float(np.nanmin(dmin)) if np.isfinite(dmin).any() else float("nan"),
                "dmin_med": _q(dmin, 0.5),
                "below_r": int(np.nansum(_col(ok, "steps_below_safety_radius"))),
                "wall": _q(_col(ok, "wall_time_s"), 0.5),
            }
        )
    return rows


def markdown_table(rows: list[dict[str, Any]]) -> str:
    """The per-configuration table in markdown."""
    head = (
        "| configuration | runs | failed | covered at end (median) | time to 90 % [s] "
        "median (IQR) | time to 99 % [s] median (IQR) | min pair distance [m] min / median "
        "| steps below r | wall per run [s] |\n"
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|\n"
    )
    lines = []
    for r in rows:
        runs = f"{r['runs']}" if r["runs"] == r["planned"] else f"{r['runs']} of {r['planned']}"
        covered = _fmt(r["covered_end"], 2) + (" %" if np.isfinite(r["covered_end"]) else "")
        lines.append(
            f"| {r['configuration']} | {runs} | {r['failed']} | {covered} "
            f"| {time_cell(r['t90'])} | {time_cell(r['t99'])} "
            f"| {_fmt(r['dmin_min'], 3)} / {_fmt(r['dmin_med'], 3)} | {r['below_r']} "
            f"| {_fmt(r['wall'])} |"
        )
    return head + "\n".join(lines) + "\n"


def _markdown(
    plan: dict[str, Any], table: Any, rows: list[dict[str, Any]], figs: list[Path]
) -> str:
    spec = plan["spec"]
    title = spec.get("name") or "sweep"
    n_failed = int((table["status"] == "failed").sum()) if len(table) else 0
    parts = [f"# Sweep report: {title}\n"]
    if spec.get("description"):
        parts.append(f"{spec['description']}\n")
    fixed = ", ".join(f"`{s}`" for s in spec.get("set", [])) or "none"
    seeds = spec["seeds"]
    if isinstance(seeds, dict):  # a seed range, as sweep.json keeps it
        seeds = range(seeds.get("start", 0), seeds["stop"], seeds.get("step", 1))
    seed_text = (
        f"{len(seeds)} seeds ({seeds[0]}…{seeds[-1]})" if len(seeds) > 2 else str(list(seeds))
    )
    parts.append(
        f"Base scenario `{spec['base']}`; fixed overrides: {fixed}; varied: "
        f"{', '.join(f'`{k}`' for k in plan['keys']) or 'nothing'} ({spec['mode']}); "
        f"{seed_text}. {len(table)} of {len(plan['runs'])} planned runs recorded, "
        f"{n_failed} failed.\n"
    )
    parts.append(markdown_table(rows))
    parts.append(
        "Medians and inter-quartile ranges are over the seeds of each configuration, ok runs "
        'only; a run that did not reach a fraction before its final time counts as "never", '
        "later than every time (docs/sweeps.md): the median is never when more than half never "
        "got there.\n"
    )
    parts.extend(f"![{p.stem}]({p.name})\n" for p in figs)
    failed = table[table["status"] == "failed"] if len(table) else table
    if len(failed):
        parts.append("## Failed runs\n")
        by_error = failed.groupby("error", sort=False)
        for err, sub in by_error:
            ids = ", ".join(f"`{r}`" for r in sub["run_id"].head(5))
            more = f" and {len(sub) - 5} more" if len(sub) > 5 else ""
            parts.append(f"- {len(sub)} run(s) ({ids}{more}): {err}")
        parts.append("")
    return "\n".join(parts)


def make_report(out: Path) -> list[Path]:
    """Write the figures and report.md into out/report/; returns the paths written."""
    plan, table, curves = load_sweep_dir(out)
    labels = [describe_configuration(plan["keys"], cfg) for cfg in plan["configurations"]]
    rep = out / REPORT_DIR
    try:
        rep.mkdir(parents=True, exist_ok=True)
        figs = []
        if len(table):
            figs = [
                _bands(plan, table, curves, labels, rep / "covered_fraction_bands.png"),
                _times(plan, table, rep / "time_to_90_99.png"),
                _min_distance(plan, table, labels, rep / "min_distance.png"),
            ]
        rows = report_rows(plan, table, labels)
        md = rep / "report.md"
        write_atomic(md, _markdown(plan, table, rows, figs))
    except OSError as err:  # a read-only or full file system
        raise SweepError(f"cannot write the report into {rep}: {err.strerror or err}") from None
    return [*figs, md]


__all__ = ["make_report", "markdown_table", "report_rows"]
