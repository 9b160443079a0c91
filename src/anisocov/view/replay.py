"""`anisocov view DIR`: a self-contained HTML replay of a saved run (issue 15; docs/view.md).

The replay is made in layers, each its own module:

- the frame store and the quantisation of the coverage level (`frame_store`);
- the size plan that keeps a page under its limit (`replay_size`);
- what the page shows, NumPy only and unit-tested (`replay_state`: `replay_data`,
  `state_at`, the reference of what the page's CustomJS computes);
- the page itself, here: `replay_document` lays out the Bokeh models (the map with the agents,
  the time panels of Fig. 6(a), Fig. 6(b) and the modes, the controls) and `write_replay`
  writes it with Bokeh's inline resources (`pages.html_page`), so the file works opened from
  disk with no server and no network.

The coverage frames are the run's snapshots (`coverage_snapshot`), the frames of
`anisocov run --view` (`frames.nc`, `frame_store.FRAMES_FILE`, or `coverage_frames` of an
in-memory result) and the final level, each quantised to one byte per cell
(`frame_store.quantise`); the page decodes the frame at or before the selected time.
"""

from __future__ import annotations

import functools
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .drawing import AGENT_COLOURS, PARULA_ANCHORS
from .frame_store import LEVELS, OUTSIDE, dequantise
from .pages import bokeh, html_page, html_text, write_html_atomic
from .replay_state import (
    MODE_LABELS,
    SECTOR_POINTS,
    ReplayData,
    mode_segments,
    replay_data,
    state_at,
)

if TYPE_CHECKING:
    import xarray as xr

VIEW_FILE = "view.html"
"""The page `anisocov run --view` and `anisocov view DIR` write by default."""
MODE_COLOURS = {"coverage": "#ffffff", "avoidance": "#e6194b", "transit": "#f032e6"}
OUTSIDE_COLOUR = "#9e9e9e"


def palette(n: int = 256) -> list[str]:
    """n hex colours of the Fig. 5 map (blue Q = 0 to yellow Q = C*), the parula-like anchors
    of `drawing.PARULA_ANCHORS` interpolated linearly at equal spacing."""
    anchors = np.asarray(PARULA_ANCHORS, dtype=float)
    pos = np.linspace(0.0, 1.0, anchors.shape[0])
    x = np.linspace(0.0, 1.0, n)
    rgb = np.stack([np.interp(x, pos, anchors[:, c]) for c in range(3)], axis=1)
    return ["#" + "".join(f"{round(255 * v):02x}" for v in row) for row in rgb]


# ---------------------------------------------------------------------- the page's code


_UPDATE_JS = """
const t_req = slider.value;
const T = series.data.t;
let lo = 0, hi = T.length - 1;
while (hi - lo > 1) { const mid = (lo + hi) >> 1; if (T[mid] <= t_req) lo = mid; else hi = mid; }
const k = Math.abs(T[hi] - t_req) < Math.abs(T[lo] - t_req) ? hi : lo;
const tk = T[k];
const FT = fmeta.data.t;
let f = 0;
for (let i = 0; i < FT.length; i++) { if (FT[i] <= tk + 1e-9) f = i; }
const st = (globalThis.__anisocov_view = globalThis.__anisocov_view || {frame: -1});
if (st.frame !== f) {
  const codes = frames.data.codes[0];
  const img = image.data.image[0];
  const n = img.length, off = f * n, scale = c_star / levels;
  for (let i = 0; i < n; i++) {
    const c = codes[off + i];
    img[i] = c === outside ? NaN : c * scale;
  }
  st.frame = f;
  image.change.emit();
}
const S = series.data;
// "recent trail only": the trails and jumps of the last trail_s.value seconds (state_at's trail_s)
const t_from = trail_on.active ? tk - Math.max(0, trail_s.value) - 1e-9 : -Infinity;
let j0 = 0;
while (j0 < k && T[j0] < t_from) j0++;
const ax = [], ay = [], ath = [], au = [], aw = [], am = [], ids = [];
const sx = [], sy = [], rx = [], ry = [], tx = [], ty = [];
for (let a = 0; a < n_agents; a++) {
  const x = S["x" + a][k], y = S["y" + a][k], th = S["th" + a][k];
  ids.push(a); ax.push(x); ay.push(y); ath.push(th * 180 / Math.PI);
  au.push(S["u" + a][k]); aw.push(S["w" + a][k]); am.push(mode_labels[S["m" + a][k]]);
  const alpha = alphas[a], radius = radii[a];
  for (const [back, X, Y] of [[0, sx, sy], [1, rx, ry]]) {
    const h = th + back * Math.PI, px = [x], py = [y];
    for (let j = 0; j < n_arc; j++) {
      const ang = h - alpha + (2 * alpha) * j / (n_arc - 1);
      px.push(x + radius * Math.cos(ang)); py.push(y + radius * Math.sin(ang));
    }
    px.push(x); py.push(y);
    X.push(px); Y.push(py);
  }
  const X = S["x" + a], Y = S["y" + a], B = S["b" + a], lx = [], ly = [];
  for (let j = j0; j <= k; j++) {
    if (B[j] && j > j0) { lx.push(NaN); ly.push(NaN); }
    lx.push(X[j]); ly.push(Y[j]);
  }
  tx.push(lx); ty.push(ly);
}
agents.data = {agent: ids, x: ax, y: ay, theta_deg: ath, u: au, omega: aw, mode_name: am,
               colour: ids.map((a) => agent_colours[a % agent_colours.length]),
               fill: am.map((m) => mode_colours[m])};
sectors.data = {xs: sx, ys: sy, agent: ids};
rear.data = {xs: rx, ys: ry, agent: ids};
trails.data = {xs: tx, ys: ty, colour: ids.map((a) => agent_colours[a % agent_colours.length])};
const J = jumps_all.data, shown = {t: [], agent: [], x0: [], y0: [], x1: [], y1: []};
for (let j = 0; j < J.t.length; j++) {
  if (J.t[j] <= tk + 1e-9 && J.t[j] >= t_from) {
    for (const key in shown) shown[key].push(J[key][j]);
  }
}
jumps.data = shown;
for (const c of cursors) c.location = tk;
const kinds = fmeta.data.kind;
status.text = "t = " + tk.toFixed(2) + " s | covered " + (100 * S.cov[k]).toFixed(2) +
  " % of D | E/E0 = " + S.err[k].toFixed(4) + " | Q shown: " + kinds[f] + " at t = " +
  FT[f].toFixed(2) + " s";
"""

_PLAY_JS = """
// play at speed.value simulated seconds per real second, measured on the clock (not per tick)
const st = (globalThis.__anisocov_play = globalThis.__anisocov_play || {timer: null});
if (st.timer !== null) { clearInterval(st.timer); st.timer = null; }
if (toggle.active) {
  toggle.label = "\u275a\u275a Pause";
  if (slider.value >= slider.end) slider.value = slider.start;
  // the play's own time st.v: the slider rounds what it is given to its step, so reading it
  // back would lose the fraction each tick; a slider moved by hand meanwhile is followed
  st.last = performance.now();
  st.v = st.seen = slider.value;
  st.timer = setInterval(() => {
    const now = performance.now();
    if (slider.value !== st.seen) st.v = slider.value;
    st.v += parseFloat(speed.value) * (now - st.last) / 1000;
    st.last = now;
    if (st.v >= slider.end) { st.v = slider.end; toggle.active = false; }
    slider.value = st.v;
    st.seen = slider.value;
  }, interval);
} else {
  toggle.label = "\u25b6 Play";
}
"""

_KEYS_JS = """
// Left / right arrow: the previous / next stored coverage level (a snapshot or a recorded
// frame); with Shift: the previous / next instant of the page's time base. Installed once,
// in the capture phase, so the slider's own keyboard step (its smallest step) never runs;
// keys typed into an input or a select are left alone.
const st = (globalThis.__anisocov_keys = globalThis.__anisocov_keys || {on: false});
if (!st.on) {
  st.on = true;
  window.addEventListener("keydown", (ev) => {
    if (ev.key !== "ArrowLeft" && ev.key !== "ArrowRight") return;
    const path = ev.composedPath ? ev.composedPath() : [];
    if (path.some((el) => el && ["INPUT", "SELECT", "TEXTAREA"].includes(el.tagName))) return;
    ev.preventDefault();
    ev.stopPropagation();
    const T = ev.shiftKey ? series.data.t : fmeta.data.t;
    const v = slider.value;
    let next = v;
    if (ev.key === "ArrowRight") {
      for (let i = 0; i < T.length; i++) { if (T[i] > v + 1e-9) { next = T[i]; break; } }
    } else {
      for (let i = T.length - 1; i >= 0; i--) { if (T[i] < v - 1e-9) { next = T[i]; break; } }
    }
    slider.value = Math.min(slider.end, Math.max(slider.start, next));
  }, true);
}
"""

SPEEDS = (1, 5, 20, 60)
"""The play speeds offered [simulated s per real s]: ×N plays N simulated seconds a second."""


def default_speed(duration: float) -> int:
    """The play speed first selected: the fastest of `SPEEDS` that still takes 20 s or more for
    the whole run (×1 below 100 s), so the paper's 600 s take 30 s at ×20."""
    return max([v for v in SPEEDS if v * 20.0 <= duration], default=SPEEDS[0])


TRAIL_SECONDS = 30.0
"""The window of "recent trail only" first offered [s]."""

_TAP_JS = """
slider.value = Math.min(slider.end, Math.max(slider.start, cb_obj.x));
"""


def _series_source(data: ReplayData) -> dict[str, Any]:
    cols: dict[str, Any] = {
        "t": data.times.astype(float),
        "cov": data.covered.astype(np.float32),
        "err": data.error.astype(np.float32),
    }
    for a in range(data.n_agents):
        cols[f"x{a}"] = data.poses[:, a, 0].astype(np.float32)
        cols[f"y{a}"] = data.poses[:, a, 1].astype(np.float32)
        cols[f"th{a}"] = data.poses[:, a, 2].astype(np.float32)
        cols[f"u{a}"] = data.speed[:, a].astype(np.float32)
        cols[f"w{a}"] = data.omega[:, a].astype(np.float32)
        cols[f"m{a}"] = data.mode[:, a].astype(np.int8)
        cols[f"b{a}"] = data.breaks[:, a].astype(np.int8)
    return cols


# ------------------------------------------------------------------------------ the page


def replay_document(data: ReplayData) -> Any:
    """The replay page as a Bokeh Document (see docs/view.md for what it shows): a header, the
    controls (play, speed, the time slider, the recent-trail option) and the status line above
    the map and, right of it, the three time panels, each with a cursor at the selected time;
    the arrow keys (`_KEYS_JS`, installed when the document is ready) step the time."""
    from bokeh.document import Document

    bk = bokeh()
    t0, t1 = float(data.times[0]), float(data.times[-1])
    init = state_at(data, t0)
    m, image = _map_figure(bk, data, init["frame"])
    sources, jump_marks = _map_agents(bk, m, data, init)
    sources["image"] = image
    _map_legend(bk, m, jump_marks)

    series = bk.ColumnDataSource(_series_source(data), name="series")
    t_range = bk.Range1d(t0, t1 if t1 > t0 else t0 + 1.0, bounds=(t0, max(t1, t0 + 1.0)))
    cursors: list[Any] = []
    panel = functools.partial(_time_panel, bk, t_range, cursors, t0)
    d = _distances_panel(bk, data, panel)
    e = _error_panel(bk, data, series, panel)
    s = _modes_panel(bk, data, sources["jumps_all"], panel)
    toggle, speed, slider, status, trail, keys = _controls(bk, data, init, series, sources, cursors)
    tap = bk.CustomJS(args=dict(slider=slider), code=_TAP_JS)
    for p in (d, e, s):
        p.js_on_event("tap", tap)
    head = _header(bk, data)
    controls = bk.row(toggle, speed, slider, *trail)
    doc = Document()
    doc.add_root(bk.column(head, controls, status, bk.row(m, bk.column(d, e, s))))
    doc.js_on_event("document_ready", keys)
    return doc


def _map_figure(bk: Any, data: ReplayData, frame: int) -> tuple[Any, Any]:
    """(the map: the coverage level of frame `frame` as an image with its colour bar, the
    circular obstacles and the polygon rings; the image's source, which the page's CustomJS
    refills as the time moves)."""
    x0, x1, y0, y1 = data.extent
    mapper = bk.LinearColorMapper(
        palette=palette(), low=0.0, high=data.c_star, nan_color=OUTSIDE_COLOUR,
        high_color=palette()[-1], low_color=palette()[0],
    )  # fmt: skip
    frame_w = 560
    frame_h = max(120, round(frame_w * (y1 - y0) / max(x1 - x0, 1e-9)))
    if frame_h > 640:
        frame_w, frame_h = round(frame_w * 640 / frame_h), 640
    m = bk.figure(
        name="map",
        title="Coverage level Q (blue = 0, yellow = C*) with agents, sectors and trails",
        x_range=bk.Range1d(x0, x1, bounds=(x0, x1)),
        y_range=bk.Range1d(y0, y1, bounds=(y0, y1)),
        frame_width=frame_w,
        frame_height=frame_h,
        tools="pan,wheel_zoom,box_zoom,reset,save",
        active_scroll=None,
        x_axis_label="x [m]",
        y_axis_label="y [m]",
        toolbar_location="above",
    )
    m.grid.visible = False
    q0 = np.ascontiguousarray(dequantise(data.frame_codes[frame], data.c_star).astype(np.float32))
    image = bk.ColumnDataSource({"image": [q0]}, name="coverage_image")
    m.image(image="image", x=x0, y=y0, dw=x1 - x0, dh=y1 - y0, color_mapper=mapper,
            source=image, name="coverage")  # fmt: skip
    # a horizontal bar below the map, its title above it and its tick labels below: a vertical
    # bar's title is drawn by Bokeh beside its low end, over the 0 label
    m.add_layout(bk.ColorBar(color_mapper=mapper, orientation="horizontal", height=10,
                             title=f"coverage level Q (C* = {data.c_star:g})",
                             title_text_font_style="normal", name="q_colorbar"),
                 "below")  # fmt: skip
    if data.obstacles.size:
        m.circle(x=data.obstacles[:, 0], y=data.obstacles[:, 1], radius=data.obstacles[:, 2],
                 fill_color=None, line_color="black", line_width=1.5)  # fmt: skip
    if data.rings:  # polygon obstacles outlined, the domain's boundary and holes as walls
        closed = [np.vstack([r, r[:1]]) for r in data.rings]
        m.multi_line(xs=[c[:, 0].tolist() for c in closed], ys=[c[:, 1].tolist() for c in closed],
                     line_color="black", line_width=[1.5 if k == 2 else 2.5
                                                     for k in data.ring_roles],
                     name="walls")  # fmt: skip
    return m, image


def _map_agents(
    bk: Any, m: Any, data: ReplayData, init: dict[str, Any]
) -> tuple[dict[str, Any], Any]:
    """The agents on the map at the first instant (`state_at`): trails, rear and forward
    sectors, the jumps done so far, the agents' markers with their hover tooltips. Returns the
    sources the page's CustomJS updates (trails, rear, sectors, jumps_all, jumps, agents) and
    the jumps' markers (for the legend)."""
    ColumnDataSource = bk.ColumnDataSource
    colours = [AGENT_COLOURS[a % len(AGENT_COLOURS)] for a in range(data.n_agents)]
    trails = ColumnDataSource({**init["trails"], "colour": colours}, name="trails")
    m.multi_line(xs="xs", ys="ys", line_color="colour", line_width=1.4, line_alpha=0.9,
                 source=trails, name="trail")  # fmt: skip
    rear = ColumnDataSource({**init["rear"], "agent": init["agents"]["agent"]}, name="rear_sectors")
    m.patches(xs="xs", ys="ys", source=rear, fill_alpha=0.0, line_color="white", line_width=1.0,
              line_dash="dashed", name="rear_sector")  # fmt: skip
    sectors = ColumnDataSource({**init["sectors"], "agent": init["agents"]["agent"]},
                               name="sectors")  # fmt: skip
    m.patches(xs="xs", ys="ys", source=sectors, fill_alpha=0.0, line_color="#1a1a1a",
              line_width=3.2)  # fmt: skip
    m.patches(xs="xs", ys="ys", source=sectors, fill_color="white", fill_alpha=0.12,
              line_color="white", line_width=1.4, name="sector")  # fmt: skip
    jumps_all = ColumnDataSource({k: np.asarray(v).tolist() for k, v in data.jumps.items()},
                                 name="jumps_all")  # fmt: skip
    jumps = ColumnDataSource(init["jumps"], name="jumps")
    m.segment(x0="x0", y0="y0", x1="x1", y1="y1", source=jumps, line_color="black",
              line_dash=[4, 3], line_width=1.2)  # fmt: skip
    jump_marks = m.scatter(x="x1", y="y1", source=jumps, marker="star", size=11,
                           fill_color="#ffe000", line_color="black")  # fmt: skip
    agent_data = {**init["agents"], "colour": colours,
                  "fill": [MODE_COLOURS[mn] for mn in init["agents"]["mode_name"]]}  # fmt: skip
    agents = ColumnDataSource(agent_data, name="agents")
    dots = m.scatter(x="x", y="y", source=agents, size=12, fill_color="fill",
                     line_color="colour", line_width=3, name="agent")  # fmt: skip
    m.add_tools(
        bk.HoverTool(
            renderers=[dots],
            tooltips=[
                ("agent", "@agent"),
                ("pose", "x = @x{0.00} m, y = @y{0.00} m, θ = @theta_deg{0.0}°"),
                ("speed", "u = @u{0.000} m/s, ω = @omega{0.000} rad/s"),
                ("mode", "@mode_name"),
            ],
        )
    )
    sources = {"trails": trails, "rear": rear, "sectors": sectors, "jumps_all": jumps_all,
               "jumps": jumps, "agents": agents}  # fmt: skip
    return sources, jump_marks


def _map_legend(bk: Any, m: Any, jump_marks: Any) -> None:
    """The map's legend below it: the fill colour of each mode, and the supervisor's jumps."""
    items = [
        bk.LegendItem(
            label=name,
            renderers=[
                m.scatter(x=[math.nan], y=[math.nan], size=10, fill_color=col, line_color="black")
            ],
        )
        for name, col in MODE_COLOURS.items()
    ]
    # a glyph of its own, as the modes': the jumps' renderer draws nothing before the first jump,
    # and a legend item draws its marker from its renderer's data
    star = m.scatter(x=[math.nan], y=[math.nan], marker="star", size=11, fill_color="#ffe000",
                     line_color="black", name="jump_legend_marker")  # fmt: skip
    items.append(bk.LegendItem(label="supervisor jump", renderers=[star]))
    m.add_layout(
        bk.Legend(items=items, title="mode", location="top_left", label_text_font_size="8pt"),
        "below",
    )
    m.legend.orientation = "horizontal"


def _time_panel(
    bk: Any,
    t_range: Any,
    cursors: list[Any],
    t0: float,
    title: str,
    y_label: str,
    height: int,
    name: str,
) -> Any:
    """A panel over time (sharing `t_range`) with a cursor at the selected time, added to
    `cursors` (the page's CustomJS moves them all)."""
    p = bk.figure(title=title, x_range=t_range, width=620, height=height, name=name,
                  x_axis_label="time [s]", y_axis_label=y_label,
                  tools="xpan,xwheel_zoom,reset,save", active_scroll=None,
                  toolbar_location="above")  # fmt: skip
    c = bk.Span(location=t0, dimension="height", line_color="black", line_width=1.5,
                name=f"cursor_{name}")  # fmt: skip
    p.add_layout(c)
    cursors.append(c)
    return p


def _distances_panel(bk: Any, data: ReplayData, panel: Any) -> Any:
    """Fig. 6(a) over time: the pair distances d_ij (the first 45 drawn, each hideable), the
    safety radius r and the detection radius R."""
    d = panel("Fig. 6(a): inter-agent distances", "distance [m]", 260, "fig6a")
    d_src = bk.ColumnDataSource({"t": data.times, **{lab: data.pair_distance[:, j]
                                 for j, lab in enumerate(data.pair_labels)}})  # fmt: skip
    for j, lab in enumerate(data.pair_labels[:45]):
        d.line("t", lab, source=d_src, line_color=AGENT_COLOURS[j % len(AGENT_COLOURS)],
               line_width=1.0, legend_label=lab)  # fmt: skip
    d.add_layout(bk.Span(location=data.safety_radius, dimension="width", line_color="red",
                         line_width=1.5))  # fmt: skip
    d.add_layout(bk.Span(location=data.radius, dimension="width", line_color="black",
                         line_dash="dashed", line_width=1.5))  # fmt: skip
    d.line(
        [math.nan],
        [math.nan],
        line_color="red",
        legend_label=f"avoidance r = {data.safety_radius:g} m",
    )
    d.line(
        [math.nan],
        [math.nan],
        line_color="black",
        line_dash="dashed",
        legend_label=f"detection R = {data.radius:g} m",
    )
    top = float(np.nanmax(data.pair_distance)) if data.pair_distance.size else 0.0
    d.y_range = bk.Range1d(0.0, max(top * 1.05, 1.15 * data.radius))
    if d.legend:
        d.legend.label_text_font_size = "7pt"
        d.legend.click_policy = "hide"
        d.legend.ncols = 2 if len(data.pair_labels) > 8 else 1
        d.add_layout(d.legend[0], "right")
    return d


def _error_panel(bk: Any, data: ReplayData, series: Any, panel: Any) -> Any:
    """Fig. 6(b) over time: E(t)/E(0), the covered fraction and the supervisor's activations."""
    e = panel("Fig. 6(b): normalised error E/E0 and covered fraction", "E/E0, fraction",
              240, "fig6b")  # fmt: skip
    if data.activation_times.size:
        e.segment(x0=data.activation_times, x1=data.activation_times, y0=0.0, y1=1.0,
                  line_color="#999999", line_alpha=0.5,
                  legend_label="supervisor activation")  # fmt: skip
    e.line(
        "t", "err", source=series, line_color="#1f77b4", line_width=1.6, legend_label="E(t)/E(0)"
    )
    e.line("t", "cov", source=series, line_color="#ff7f0e", line_dash="dashed", line_width=1.2,
           legend_label="covered fraction")  # fmt: skip
    e.y_range = bk.Range1d(0.0, 1.02)
    e.legend.label_text_font_size = "7pt"
    e.legend.click_policy = "hide"
    e.add_layout(e.legend[0], "right")
    return e


def _modes_panel(bk: Any, data: ReplayData, jumps_all: Any, panel: Any) -> Any:
    """The mode of each agent over time (one strip per agent, `mode_segments`) with the
    supervisor's jumps as stars, each with its tooltip."""
    s = panel("Mode of each agent (supervisor jumps: stars)", "agent",
              max(120, 40 + 22 * data.n_agents), "modes")  # fmt: skip
    segs = mode_segments(data)
    seg_src = bk.ColumnDataSource({
        **segs, "bottom": [a - 0.4 for a in segs["agent"]], "top": [a + 0.4 for a in segs["agent"]],
        "colour": [MODE_COLOURS[mn] for mn in segs["mode"]],
    })  # fmt: skip
    quads = s.quad(left="left", right="right", bottom="bottom", top="top", source=seg_src,
                   fill_color="colour", line_alpha=0.0)  # fmt: skip
    s.add_tools(bk.HoverTool(renderers=[quads], tooltips=[("agent", "@agent"), ("mode", "@mode"),
                                                          ("from", "@left{0.00} s"),
                                                          ("to", "@right{0.00} s")]))  # fmt: skip
    stars = s.scatter(x="t", y="agent", source=jumps_all, marker="star", size=10,
                      fill_color="#ffe000", line_color="black")  # fmt: skip
    jump_tip = [("supervisor jump", "agent @agent at t = @t{0.00} s")]
    s.add_tools(bk.HoverTool(renderers=[stars], tooltips=jump_tip))
    s.y_range = bk.Range1d(-0.6, data.n_agents - 0.4)
    s.yaxis.ticker = list(range(data.n_agents))
    s.background_fill_color = "#dddddd"
    return s


def _controls(
    bk: Any,
    data: ReplayData,
    init: dict[str, Any],
    series: Any,
    sources: dict[str, Any],
    cursors: list[Any],
) -> tuple[Any, Any, Any, Any, tuple[Any, Any], Any]:
    """(the play toggle, the speed select, the time slider, the status line, the recent-trail
    checkbox and its window [s], the arrow keys' CustomJS): the slider and the trail controls
    run `_UPDATE_JS` on every change (the frame, the agents, the trails, the jumps, the cursors
    and the status of the instant nearest its value), the toggle `_PLAY_JS`."""
    t0, t1 = float(data.times[0]), float(data.times[-1])
    step = float(np.min(np.diff(data.times))) if data.times.size > 1 else 1.0
    base_step = float(np.median(np.diff(data.times))) if data.times.size > 1 else 1.0
    slider = bk.Slider(start=t0, end=t1 if t1 > t0 else t0 + base_step, value=t0,
                       step=min(step, base_step), title="time [s]", name="time_slider",
                       width=560, format="0[.]00")  # fmt: skip
    status = bk.Div(text=init["status"], name="status", width=900,
                    styles={"font-family": "monospace", "font-size": "13px"})  # fmt: skip
    fmeta = bk.ColumnDataSource({"t": data.frame_times, "kind": list(data.frame_kinds)},
                                name="frame_meta")  # fmt: skip
    frames = bk.ColumnDataSource(
        {"codes": [data.frame_codes.reshape(data.frame_codes.shape[0], -1)]}, name="frames"
    )
    trail_on = bk.Checkbox(label="recent trail only", active=False, name="trail_recent",
                           margin=(28, 4, 5, 16))  # fmt: skip
    trail_s = bk.Spinner(value=TRAIL_SECONDS, low=0.0, step=5.0, width=80, name="trail_seconds",
                         title="last [s]")  # fmt: skip
    update = bk.CustomJS(
        args=dict(
            trail_on=trail_on, trail_s=trail_s,
            slider=slider, series=series, fmeta=fmeta, frames=frames, image=sources["image"],
            agents=sources["agents"], sectors=sources["sectors"], rear=sources["rear"],
            trails=sources["trails"], jumps=sources["jumps"], jumps_all=sources["jumps_all"],
            cursors=cursors, status=status, n_agents=data.n_agents,
            c_star=data.c_star, levels=LEVELS, outside=OUTSIDE, radii=data.radii.tolist(),
            alphas=data.half_angles.tolist(), n_arc=SECTOR_POINTS, mode_labels=list(MODE_LABELS),
            mode_colours=MODE_COLOURS, agent_colours=list(AGENT_COLOURS),
        ),
        code=_UPDATE_JS,
    )  # fmt: skip
    slider.js_on_change("value", update)
    trail_on.js_on_change("active", update)
    trail_s.js_on_change("value", update)
    toggle = bk.Toggle(label="\u25b6 Play", active=False, width=90, name="play",
                       margin=(24, 5, 5, 5))  # fmt: skip
    speed = bk.Select(
        title="speed [simulated s per s]", value=str(default_speed(t1 - t0)),
        options=[(str(v), f"×{v} ({v} s/s)") for v in SPEEDS], width=170, name="speed",
    )  # fmt: skip
    play = bk.CustomJS(args=dict(toggle=toggle, slider=slider, speed=speed, interval=50),
                       code=_PLAY_JS)  # fmt: skip
    toggle.js_on_change("active", play)
    keys = bk.CustomJS(args=dict(slider=slider, series=series, fmeta=fmeta), code=_KEYS_JS)
    return toggle, speed, slider, status, (trail_on, trail_s), keys


def _header(bk: Any, data: ReplayData) -> Any:
    """The page's title and a line on what it holds (and what was thinned) and how to use it."""
    ny, nx = data.frame_codes.shape[1:]
    return bk.Div(text=f"<h3 style='margin:4px 0'>{html_text(data.title)}</h3>"
                  f"<p style='margin:0;font-size:12px'>{ny} x {nx} cells, "
                  f"{len(data.frame_times)} coverage frames, {data.n_agents} agents, "
                  f"R = {data.radius:g} m, α = {math.degrees(data.half_angle):.4g}°, "
                  f"r = {data.safety_radius:g} m. Slider or a click on a time panel picks the "
                  "time; ←/→ step one stored coverage level (Shift: one instant); hover an "
                  "agent for its pose, speed and mode."
                  f"{' Page ' + html_text(data.thinned) + '.' if data.thinned else ''}"
                  "</p>", width=1200)  # fmt: skip


def write_replay(
    ds: xr.Dataset,
    path: str | os.PathLike[str],
    frames: xr.Dataset | None = None,
    max_bytes: int | None = None,
) -> Path:
    """Write the replay page of a result Dataset (and the frames of `anisocov run --view`, when
    given) to `path`, under max_bytes (default MAX_PAGE_BYTES, see `replay_data`); returns the
    path. Nothing is written when it raises (ViewError)."""
    data = replay_data(ds, frames, max_bytes=max_bytes)
    return write_html_atomic(path, html_page(replay_document(data), data.title))
