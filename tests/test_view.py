"""The browser replay (issue 15; docs/view.md): its data functions against closed forms, the
CLI's refusals, and the pages themselves in a real headless Chromium driven by Playwright
(skipped, with the reason, only where Chromium or Playwright is not installed; CI installs
Debian's chromium)."""

from __future__ import annotations

import math
import os
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anisocov.cli import main
from anisocov.model.sensing import Footprint, forward_sector_mask, rear_sector_mask
from anisocov.view import frame_store, replay, replay_size, replay_state

RUN_ARGS = [
    "run", "paper", "--set", "simulation.duration=120",
    "--set", "simulation.snapshot_times=[0, 25, 50, 75, 100, 120]",
    "--view", "--no-figures", "--quiet",
]  # fmt: skip


# ------------------------------------------------------------------------- data functions


@settings(max_examples=60, deadline=None)
@given(
    c_star=st.floats(0.1, 10.0),
    seed=st.integers(0, 2**31 - 1),
)
def test_quantisation_round_trip_is_within_half_a_level(c_star: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    q = rng.uniform(0.0, c_star, size=(7, 9))
    q[0, 0], q[0, 1] = 0.0, c_star
    back = frame_store.dequantise(frame_store.quantise(q, c_star), c_star)
    assert np.max(np.abs(back - q)) <= c_star / (2 * frame_store.LEVELS) * (1 + 1e-12)


def test_quantisation_saturates_above_c_star_and_marks_cells_outside_d() -> None:
    q = np.array([[-1.0, 0.5, 3.0], [np.nan, 1.0, 2.0]])
    inside = np.array([[1, 1, 1], [1, 1, 0]])
    codes = frame_store.quantise(q, 2.0, inside)
    assert codes.dtype == np.uint8
    assert codes.tolist() == [[0, 64, 254], [255, 127, 255]]  # 0.5 / 2 * 254 = 63.5 -> 64
    back = frame_store.dequantise(codes, 2.0)
    assert back[0, 2] == 2.0 and np.isnan(back[1, 0]) and np.isnan(back[1, 2])
    with pytest.raises(ValueError, match="c_star"):
        frame_store.quantise(q, 0.0)


@pytest.mark.parametrize("rear", [False, True])
def test_sector_outline_is_the_closed_form_sector(rear: bool) -> None:
    pose = np.array([3.0, -2.0, 2.5])
    radius, alpha, n = 6.0, math.pi / 6, 24
    pts = replay_state.sector_outline(pose, radius, alpha, rear=rear, n=n)
    assert pts.shape == (n + 2, 2)
    assert np.array_equal(pts[0], pose[:2]) and np.array_equal(pts[-1], pose[:2])
    axis = pose[2] + (math.pi if rear else 0.0)
    for j, p in enumerate(pts[1:-1]):
        ang = axis - alpha + 2 * alpha * j / (n - 1)
        assert p == pytest.approx(pose[:2] + radius * np.array([math.cos(ang), math.sin(ang)]))
    # the interior of the arc, pulled 1 % towards the apex, lies in the sector of sensing.py
    inner = pose[:2] + 0.99 * (pts[2:-2] - pose[:2])
    fp = Footprint(radius, alpha)
    assert forward_sector_mask(inner, pose, fp).all() != rear
    assert rear_sector_mask(inner, pose, fp).all() == rear


def test_palette_runs_from_the_blue_to_the_yellow_of_fig5() -> None:
    pal = replay.palette(256)
    assert len(pal) == 256
    assert pal[0] == "#352a87" and pal[-1] == "#f9fb0e"  # PARULA_ANCHORS[0] and [-1]


def test_view_indices_keep_the_requested_instants() -> None:
    idx = replay_size.view_indices(10_001, keep=[5, 777, 10_000, 20_000], max_instants=1000)
    assert idx[0] == 0 and idx[-1] == 10_000
    assert {5, 777} <= set(idx.tolist())
    assert np.all(np.diff(idx) > 0) and np.diff(idx).max() <= 11
    assert len(idx) <= 1000 + 3


@pytest.mark.parametrize("n_agents", [1, 3])
def test_page_of_a_synthetic_result(n_agents: int, tmp_path: Path) -> None:
    """The documented schema without `jumped` (older files: jumps inferred from the poses),
    with an obstacle, one agent (no pair) or three."""
    from test_plotting import JUMP_STEP, make_dataset

    ds = make_dataset(n_agents=n_agents)
    data = replay_state.replay_data(ds)
    assert data.frame_kinds.count("snapshot") == ds.sizes["snapshot"]
    if n_agents == 3:  # agent 2 teleports between instants JUMP_STEP - 1 and JUMP_STEP
        assert data.jumps["agent"].tolist() == [2]
        assert data.jumps["t"].tolist() == [float(ds["time"].values[JUMP_STEP])]
        assert data.breaks[:, 2].sum() == 1
        assert data.breaks[data.instant_at(float(ds["time"].values[JUMP_STEP])), 2]
        assert data.pair_distance.shape == (data.times.size, 3)
    # Q = 1.5 C* saturates at the top code; the obstacle's cells are outside D
    assert data.frame_codes.max() == frame_store.OUTSIDE
    assert set(np.unique(data.frame_codes).tolist()) <= {0, frame_store.LEVELS, frame_store.OUTSIDE}
    path = replay.write_replay(ds, tmp_path / "v.html")
    assert path.stat().st_size > 1e5


# ------------------------------------------------------------------------------ a real run


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("view") / "run"
    assert main([*RUN_ARGS, "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def dataset(run_dir: Path) -> Any:
    from anisocov.sim.result import load_result

    return load_result(run_dir)


def test_run_view_writes_the_page_and_the_frame_store(run_dir: Path, dataset: Any) -> None:
    page = run_dir / replay.VIEW_FILE
    assert page.is_file() and page.stat().st_size < 15e6
    text = page.read_text(encoding="utf-8")
    assert "<script src=" not in text and "cdn.bokeh.org" not in text  # everything inlined
    frames = frame_store.load_frames(run_dir / frame_store.FRAMES_FILE)
    assert frames is not None
    assert frames["coverage_frames"].dtype == np.uint8
    assert frames.sizes["frame"] == frame_store.FRAMES_PER_RUN + 1  # t = 0, 0.6, ..., 120 s
    # the last frame (t = 120 s) is the final coverage level, quantised
    assert frames["frame_time"].values[-1] == 120.0
    inside = dataset["in_domain"].values == 1
    back = frame_store.dequantise(frames["coverage_frames"].values[-1], dataset.attrs["c_star"])
    q = np.minimum(dataset["final_coverage"].values, dataset.attrs["c_star"])
    assert np.max(np.abs(back[inside] - q[inside])) <= 0.5 / frame_store.LEVELS + 1e-9
    assert np.isnan(back[~inside]).all()


def test_replay_data_follows_the_dataset(dataset: Any) -> None:
    data = replay_state.replay_data(dataset)
    t = dataset["time"].values
    k50 = data.instant_at(50.0)
    assert data.times[k50] == 50.0
    j = int(np.flatnonzero(t == 50.0)[0])
    assert data.poses[k50, :, 0].tolist() == dataset["pos_x"].values[j].tolist()
    assert data.covered[k50] == dataset["covered_fraction"].values[j]
    # every recorded jump is listed, and the trail is broken at it
    jumped = dataset["jumped"].values
    assert len(data.jumps["t"]) == int(jumped[1:].sum())
    for tj, a in zip(data.jumps["t"], data.jumps["agent"], strict=True):
        kk = int(np.flatnonzero(data.times == tj)[0])
        assert data.breaks[kk, a]
    state = replay_state.state_at(data, 50.0)
    assert state["status"].startswith("t = 50.00 s | covered ")
    assert data.frame_kinds[state["frame"]] == "snapshot" and data.frame_times[state["frame"]] == 50


def test_view_refuses_bad_input_with_one_message(
    tmp_path: Path, run_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    cases = [
        ([str(tmp_path / "missing")], "no run or sweep directory"),
        ([str(empty)], "neither a run directory (no result.nc"),
        ([str(run_dir), "--html", str(tmp_path / "no" / "dir" / "v.html")], "does not exist"),
        ([str(run_dir), "--html", str(empty)], "is a directory"),
    ]
    if os.geteuid() != 0:  # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        cases.append(([str(run_dir), "--html", str(ro / "v.html")], "not writable"))
    if Path("/proc/self").is_dir():  # no file can be made there, not even by root
        cases.append(([str(run_dir), "--html", "/proc/anisocov-view.html"], "not writable"))
    for args, message in cases:
        assert main(["view", *args]) == 2
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1
    assert list(empty.iterdir()) == []
    bogus = tmp_path / "bogus"
    bogus.mkdir()
    (bogus / "result.nc").write_text("not netcdf")
    assert main(["view", str(bogus)]) == 2
    assert "not a readable anisocov result" in capsys.readouterr().err
    assert sorted(p.name for p in bogus.iterdir()) == ["result.nc"]


# ------------------------------------------------------------------------------ the browser


def _chromium() -> str | None:
    for name in (os.environ.get("ANISOCOV_CHROMIUM"), "chromium", "chromium-browser"):
        if name and (path := shutil.which(name)):
            return path
    return None


@pytest.fixture(scope="module")
def browser() -> Any:
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="playwright is not installed (pip install -e '.[test]')"
    )
    exe = _chromium()
    if exe is None:
        pytest.skip("no headless Chromium: apt-get install chromium (.ci/run installs it)")
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=exe, args=["--no-sandbox"])
        yield b
        b.close()


class Page:
    """A page opened from disk, with its console errors collected."""

    def __init__(self, browser: Any, path: Path) -> None:
        self.errors: list[str] = []
        self.page = browser.new_page(viewport={"width": 1400, "height": 1000})
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else 0)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.goto(path.resolve().as_uri())
        self.page.wait_for_function(
            "() => window.Bokeh && Bokeh.documents.length > 0 && "
            "Bokeh.documents[0].roots().length > 0 && Bokeh.index.roots.length > 0",
            timeout=60_000,
        )
        self.page.wait_for_timeout(300)

    def js(self, code: str, arg: Any = None) -> Any:
        return self.page.evaluate(code, arg)

    def model(self, name: str, attr: str) -> Any:
        return self.js(f"() => Bokeh.documents[0].get_model_by_name({name!r}).{attr}")

    def shows(self, text: str) -> bool:
        """Whether the text is drawn on the page (Playwright's text locators see into the
        shadow DOM that Bokeh renders its widgets in)."""
        loc = self.page.get_by_text(text)
        return loc.count() > 0 and loc.first.is_visible()

    def set_time(self, t: float) -> None:
        self.js(f"() => {{ Bokeh.documents[0].get_model_by_name('time_slider').value = {t}; }}")
        self.page.wait_for_timeout(400)

    def pixel(self, x: float, y: float) -> tuple[int, int, int]:
        """Screen colour of data point (x, y) of the map."""
        from PIL import Image

        sx, sy = self.js(
            """([x, y]) => {
              const v = Bokeh.index.get_one(Bokeh.documents[0].get_model_by_name('map'));
              const r = v.canvas_view.el.getBoundingClientRect();
              return [r.left + v.frame.x_scale.compute(x), r.top + v.frame.y_scale.compute(y)];
            }""",
            [x, y],
        )
        shot = self.page.screenshot(clip={"x": sx - 1, "y": sy - 1, "width": 3, "height": 3})
        import io

        img = Image.open(io.BytesIO(shot)).convert("RGB")
        return img.getpixel((1, 1))


def _hex(c: str) -> tuple[int, int, int]:
    return int(c[1:3], 16), int(c[3:5], 16), int(c[5:7], 16)


def _clear_cell(ds: Any) -> tuple[float, float, float, float]:
    """A cell uncovered (Q < C*/4) at 50 s and covered (Q >= C*) at 100 s, away from every
    trail up to 100 s and from every sector at 50 and 100 s: (x, y, Q(50), Q(100))."""
    snaps = list(ds["snapshot_time"].values)
    q50 = ds["coverage_snapshot"].values[snaps.index(50.0)]
    q100 = ds["coverage_snapshot"].values[snaps.index(100.0)]
    c_star, radius = float(ds.attrs["c_star"]), float(ds.attrs["sensing_radius"])
    gx, gy = np.meshgrid(ds["x"].values, ds["y"].values)
    t = ds["time"].values
    px, py = ds["pos_x"].values[t <= 100.0], ds["pos_y"].values[t <= 100.0]
    ok = (q50 < 0.25 * c_star) & (q100 >= c_star) & (ds["in_domain"].values == 1)
    # neighbours alike too (no pixel rounding onto another cell)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            ok &= np.roll(np.roll((q50 < 0.25 * c_star) & (q100 >= c_star), dy, 0), dx, 1)
    cand = np.argwhere(ok)
    assert cand.size, "the run has no cell uncovered at 50 s and covered by 100 s"
    best, far = None, -1.0
    for iy, ix in cand[:: max(1, len(cand) // 400)]:
        x, y = gx[iy, ix], gy[iy, ix]
        d_trail = np.min(np.hypot(px - x, py - y))
        d_agents = min(
            np.min(np.hypot(ds["pos_x"].values[t == s][0] - x, ds["pos_y"].values[t == s][0] - y))
            for s in (50.0, 100.0)
        )
        if d_agents > radius + 0.5 and d_trail > far:
            best, far = (float(x), float(y), float(q50[iy, ix]), float(q100[iy, ix])), d_trail
    assert best is not None and far > 0.5, "no cell clear of trails and sectors"
    return best


def test_replay_page_in_chromium(browser: Any, run_dir: Path, dataset: Any, tmp_path: Path) -> None:
    page = Page(browser, run_dir / replay.VIEW_FILE)
    t = dataset["time"].values
    frac50 = float(dataset["covered_fraction"].values[np.flatnonzero(t == 50.0)[0]])
    x, y, q50, _ = _clear_cell(dataset)

    page.set_time(50.0)
    status = page.model("status", "text")
    assert status.startswith("t = 50.00 s")
    got = float(re.search(r"covered (\d+\.\d+) % of D", status).group(1))
    assert got == pytest.approx(100.0 * frac50, abs=0.005)
    # the text is on the page, not only in the model
    assert page.shows(f"covered {100.0 * frac50:.2f} % of D")
    page.page.screenshot(path=str(tmp_path / "replay_t50.png"), full_page=True)
    before = page.pixel(x, y)

    # the sectors drawn are the closed-form sectors of the poses at 50 s
    j = int(np.flatnonzero(t == 50.0)[0])
    xs = page.js(
        "() => Bokeh.documents[0].get_model_by_name('sectors').data.xs.map(a => Array.from(a))"
    )
    ys = page.js(
        "() => Bokeh.documents[0].get_model_by_name('sectors').data.ys.map(a => Array.from(a))"
    )
    for a in range(dataset.sizes["agent"]):
        pose = [dataset[v].values[j, a] for v in ("pos_x", "pos_y", "theta")]
        want = replay_state.sector_outline(
            pose, dataset.attrs["sensing_radius"], dataset.attrs["half_angle"]
        )
        assert np.allclose(np.c_[xs[a], ys[a]], want, atol=1e-4)

    # the page's CustomJS draws what state_at computes from the same arrays
    data = replay_state.replay_data(
        dataset, frame_store.load_frames(run_dir / frame_store.FRAMES_FILE)
    )
    want = replay_state.state_at(data, 50.0)
    assert status == want["status"]
    trails = page.js(
        "() => Bokeh.documents[0].get_model_by_name('trails').data.xs.map(a => Array.from(a))"
    )
    for got_x, want_x in zip(trails, want["trails"]["xs"], strict=True):
        assert np.allclose(np.asarray(got_x, float), want_x, atol=1e-4, equal_nan=True)
    assert page.js("() => Bokeh.documents[0].get_model_by_name('jumps').data.t.length") == len(
        want["jumps"]["t"]
    )

    page.set_time(100.0)
    assert page.model("status", "text").startswith("t = 100.00 s")
    after = page.pixel(x, y)
    page.page.screenshot(path=str(tmp_path / "replay_t100.png"), full_page=True)
    yellow = _hex(replay.palette()[-1])
    assert max(abs(a - b) for a, b in zip(after, yellow, strict=True)) <= 8, (after, yellow)
    level = min(255, int(q50 / dataset.attrs["c_star"] * 256))
    near = [_hex(replay.palette()[i]) for i in range(max(0, level - 3), min(256, level + 4))]
    assert min(max(abs(a - b) for a, b in zip(before, c, strict=True)) for c in near) <= 8
    assert max(abs(a - b) for a, b in zip(before, after, strict=True)) > 60
    # hover tooltips name pose, speed and mode
    tips = page.js(
        "() => Bokeh.documents[0].get_model_by_name('map').toolbar.tools"
        ".filter(t => t.type === 'HoverTool' || t.tooltips).map(t => JSON.stringify(t.tooltips))"
    )
    assert any("pose" in s and "speed" in s and "mode" in s for s in tips)
    assert page.errors == []
    assert (tmp_path / "replay_t50.png").stat().st_size > 10_000


def test_play_advances_the_time(browser: Any, run_dir: Path) -> None:
    page = Page(browser, run_dir / replay.VIEW_FILE)
    page.js("() => { Bokeh.documents[0].get_model_by_name('play').active = true; }")
    page.page.wait_for_timeout(1500)
    page.js("() => { Bokeh.documents[0].get_model_by_name('play').active = false; }")
    t = float(re.match(r"t = (\d+\.\d+) s", page.model("status", "text")).group(1))
    assert t > 0.0
    assert page.errors == []


def _frame_data(run_dir: Path, dataset: Any) -> replay_state.ReplayData:
    return replay_state.replay_data(
        dataset, frame_store.load_frames(run_dir / frame_store.FRAMES_FILE)
    )


def test_an_arrow_key_steps_one_stored_coverage_level(browser, run_dir, dataset) -> None:
    """From t = 50 s (a snapshot), with the slider's handle focused: → goes to the next stored
    coverage level, ← twice to the one before 50 s, Shift+→ to the next instant of the time
    base; the slider's own step (its smallest, a fraction of a second) is never taken."""
    data = _frame_data(run_dir, dataset)
    levels = np.asarray(data.frame_times, dtype=float)
    after = float(levels[levels > 50.0 + 1e-9][0])
    before = float(levels[levels < 50.0 - 1e-9][-1])
    instant = float(data.times[data.times > 50.0 + 1e-9][0])
    assert 50.0 < instant < after  # the two steps differ
    page = Page(browser, run_dir / replay.VIEW_FILE)
    page.set_time(50.0)
    page.page.locator(".noUi-handle").first.focus()

    def value() -> float:
        return float(page.model("time_slider", "value"))

    page.page.keyboard.press("ArrowRight")
    assert value() == pytest.approx(after, abs=1e-9)
    page.page.keyboard.press("ArrowLeft")
    page.page.keyboard.press("ArrowLeft")
    assert value() == pytest.approx(before, abs=1e-9)
    page.set_time(50.0)
    page.page.keyboard.press("Shift+ArrowRight")
    assert value() == pytest.approx(instant, abs=1e-9)
    page.page.wait_for_timeout(300)
    assert page.model("status", "text").startswith(f"t = {instant:.2f} s")
    assert page.errors == []


def test_speed_is_simulated_seconds_per_real_second(browser, run_dir) -> None:
    """×N plays N simulated seconds per second of the page's clock: the slider's value at
    each of its changes during play, against performance.now() at that change, rises with
    slope N (within 10 %; the first and last change over about two seconds of play, so the
    page's own drawing time between ticks, slow on a loaded machine, does not enter)."""
    page = Page(browser, run_dir / replay.VIEW_FILE)
    options = page.js("() => Bokeh.documents[0].get_model_by_name('speed').options")
    assert [o[1] for o in options] == [f"×{v} ({v} s/s)" for v in replay.SPEEDS]
    assert "simulated s per s" in page.model("speed", "title")
    for speed in (1, 20):
        log = page.js(
            """async (speed) => {
              const doc = Bokeh.documents[0];
              doc.get_model_by_name('speed').value = String(speed);
              const slider = doc.get_model_by_name('time_slider');
              const play = doc.get_model_by_name('play');
              slider.value = slider.start;
              const log = [];
              const note = () => log.push([performance.now() / 1000, slider.value]);
              slider.properties.value.change.connect(note);
              play.active = true;
              await new Promise((r) => setTimeout(r, 2000));
              play.active = false;
              slider.properties.value.change.disconnect(note);
              return log;
            }""",
            speed,
        )
        assert len(log) >= 3
        (t_a, v_a), (t_b, v_b) = log[0], log[-1]
        assert (v_b - v_a) / (t_b - t_a) == pytest.approx(speed, rel=0.10)
    assert page.errors == []


def test_the_jump_legend_shows_its_marker_before_any_jump(browser, run_dir, dataset) -> None:
    """At t = 0 no jump is drawn on the map, yet the legend's star (#ffe000) is: its pixels
    are in the map's canvas (legend and colour bar included) and nowhere is the map itself
    that colour (its yellow is the palette's end, far from it)."""
    from io import BytesIO

    from PIL import Image

    page = Page(browser, run_dir / replay.VIEW_FILE)
    page.set_time(0.0)
    assert page.js("() => Bokeh.documents[0].get_model_by_name('jumps').data.t.length") == 0
    box = page.js(
        """() => { const v = Bokeh.index.get_one(Bokeh.documents[0].get_model_by_name('map'));
                   const r = v.canvas_view.el.getBoundingClientRect();
                   return {x: r.left, y: r.top, width: r.width, height: r.height}; }"""
    )
    rgb = np.asarray(Image.open(BytesIO(page.page.screenshot(clip=box))).convert("RGB"), int)
    star = np.abs(rgb - np.array([255, 224, 0])).max(axis=2) <= 12
    assert star.sum() >= 4
    rows = np.flatnonzero(star.any(axis=1))
    frame_bottom = page.js(
        """() => { const v = Bokeh.index.get_one(Bokeh.documents[0].get_model_by_name('map'));
                   return v.frame.bbox.bottom; }"""
    )
    assert rows.min() > frame_bottom  # below the map: in the legend, not a jump on the map
    assert page.errors == []


def test_the_colorbar_title_is_clear_of_its_tick_labels(browser, run_dir) -> None:
    """The colour bar lies below the map, horizontal, its title above the bar and its tick
    labels (0 among them) below: the title's box and the bar's never overlap."""
    page = Page(browser, run_dir / replay.VIEW_FILE)
    got = page.js(
        """() => { const doc = Bokeh.documents[0];
                   const cb = doc.get_model_by_name('q_colorbar');
                   const v = Bokeh.index.find_one(cb) || Bokeh.index.get_one(cb);
                   return {orientation: cb.orientation, title: cb.title,
                           bar: [v.bbox.top, v.bbox.bottom]}; }"""
    )
    assert got["orientation"] == "horizontal" and got["title"].startswith("coverage level Q")
    frame_bottom = page.js(
        "() => Bokeh.index.get_one(Bokeh.documents[0].get_model_by_name('map')).frame.bbox.bottom"
    )
    assert got["bar"][0] > frame_bottom  # under the map, not beside its low end
    assert page.errors == []


def test_recent_trail_only_shows_the_last_seconds(browser, run_dir, dataset) -> None:
    """With "recent trail only" and 30 s at t = 100 s, the trails drawn are those state_at
    computes with trail_s = 30: from the first instant at or after 70 s, and only the jumps
    since then; unticked, the whole trail again."""
    data = _frame_data(run_dir, dataset)
    want = replay_state.state_at(data, 100.0, trail_s=30.0)
    whole = replay_state.state_at(data, 100.0)
    k0 = int(np.flatnonzero(data.times >= 70.0 - 1e-9)[0])
    for a, xs in enumerate(want["trails"]["xs"]):  # against the arrays themselves
        pts = np.asarray(xs, float)
        np.testing.assert_allclose(
            pts[np.isfinite(pts)], data.poses[k0 : data.instant_at(100.0) + 1, a, 0]
        )
    assert len(want["jumps"]["t"]) < len(whole["jumps"]["t"])
    page = Page(browser, run_dir / replay.VIEW_FILE)
    page.set_time(100.0)
    page.js("() => { Bokeh.documents[0].get_model_by_name('trail_recent').active = true; }")
    page.page.wait_for_timeout(300)

    def drawn() -> tuple[list[Any], int]:
        xs = page.js(
            "() => Bokeh.documents[0].get_model_by_name('trails').data.xs.map(a => Array.from(a))"
        )
        n = page.js("() => Bokeh.documents[0].get_model_by_name('jumps').data.t.length")
        return xs, n

    xs, n_jumps = drawn()
    for got, ref in zip(xs, want["trails"]["xs"], strict=True):
        assert np.allclose(np.asarray(got, float), ref, atol=1e-4, equal_nan=True)
    assert n_jumps == len(want["jumps"]["t"])
    page.js("() => { Bokeh.documents[0].get_model_by_name('trail_seconds').value = 10; }")
    page.page.wait_for_timeout(300)
    xs, _ = drawn()
    ref10 = replay_state.state_at(data, 100.0, trail_s=10.0)["trails"]["xs"]
    assert [len(x) for x in xs] == [len(x) for x in ref10]
    page.js("() => { Bokeh.documents[0].get_model_by_name('trail_recent').active = false; }")
    page.page.wait_for_timeout(300)
    xs, n_jumps = drawn()
    assert [len(x) for x in xs] == [len(x) for x in whole["trails"]["xs"]]
    assert n_jumps == len(whole["jumps"]["t"])
    assert page.errors == []


@pytest.fixture(scope="module")
def compare_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("view") / "compare"
    args = ["compare", "paper", "--policies", "paper,lawnmower", "--seeds", "2",
            "--set", "simulation.duration=20", "--scheduler", "synchronous", "--no-figures",
            "--quiet", "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    return out


def test_compare_view_data_has_one_band_and_row_per_policy(compare_dir: Path) -> None:
    import pandas as pd

    from anisocov.study.sweep_view import sweep_view_data

    data = sweep_view_data(compare_dir)
    assert [b.label for b in data.bands] == ["paper", "lawnmower"]
    assert data.table["label"] == ["paper", "lawnmower"] and data.table["runs"] == [2, 2]
    runs = pd.read_parquet(compare_dir / "compare_runs.parquet")
    curves = pd.read_parquet(compare_dir / "curves.parquet")
    for b, pol in zip(data.bands, ["paper", "lawnmower"], strict=True):
        ids = runs.loc[runs["policy.name"] == pol, "run_id"]
        c = curves[curves["run_id"].isin(ids)]
        at = c[c["time"] == 10.0]["covered_fraction"].to_numpy()
        assert b.median[np.flatnonzero(b.t == 10.0)[0]] == pytest.approx(np.median(at))
        # the bound is the one compare computed for the same set-up
        t_lb = runs.loc[runs["policy.name"] == pol, "t_lb_0.9"].iloc[0]
        assert data.table["t_lb90"][data.table["label"].index(pol)] == pytest.approx(t_lb)
    assert data.bound is not None and np.all(np.diff(data.bound[0]) >= 0)


def test_compare_page_in_chromium(browser: Any, compare_dir: Path, tmp_path: Path) -> None:
    assert main(["view", str(compare_dir)]) == 0
    page = Page(browser, compare_dir / replay.VIEW_FILE)
    labels = page.model("table", "source.data.label")
    assert list(labels) == ["paper", "lawnmower"]
    # the table is drawn: one row per policy
    assert page.shows("lawnmower") and page.shows("T(90 %) [s]")
    page.js(
        "() => { Bokeh.documents[0].get_model_by_name('table').source.selected.indices = [1]; }"
    )
    page.page.wait_for_timeout(200)
    alpha = [
        page.js(f"() => Bokeh.documents[0].get_model_by_name('band_{j}').glyph.line_alpha")
        for j in (0, 1)
    ]
    alpha = [a["value"] if isinstance(a, dict) else a for a in alpha]  # {value: x} in BokehJS
    assert alpha == [pytest.approx(0.15), pytest.approx(1.0)]  # the selected row stands out
    page.page.screenshot(path=str(tmp_path / "compare.png"), full_page=True)
    assert page.errors == []


def test_sweep_view_labels_configurations_and_draws_the_bound(tmp_path: Path) -> None:
    from anisocov.study.sweep_view import sweep_view_data

    spec = tmp_path / "tiny.toml"
    spec.write_text(
        'base = "paper"\nset = ["simulation.duration=10", "domain.cell=0.25"]\nseeds = [0, 1]\n'
        '[vary]\n"agents.count" = [2, 4]\n',
        encoding="utf-8",
    )
    out = tmp_path / "sweep"
    args = ["sweep", str(spec), "--scheduler", "synchronous", "--quiet", "--out", str(out)]
    assert main(args) == 0
    data = sweep_view_data(out)
    assert data.table["label"] == ["count=2", "count=4"] and data.table["ok"] == [2, 2]
    # twice the agents, half the bound's time (B1/B2 scale with 1/N)
    t2, t4 = data.table["t_lb90"]
    assert t2 == pytest.approx(2.0 * t4, rel=1e-12)
    assert data.bound is not None
    assert np.interp(0.9, data.bound[1], data.bound[0]) == pytest.approx(t4, rel=0.01)
    assert main(["view", str(out), "--html", str(tmp_path / "s.html")]) == 0
    assert (tmp_path / "s.html").stat().st_size > 1e5


def test_replay_draws_each_agents_own_sector_and_the_polygon_walls(tmp_path: Path) -> None:
    """A mixed team's sectors have each agent's R_i, alpha_i; a polygonal world's rings are
    on the page (issue 13 datasets)."""
    from anisocov import load_scenario
    from anisocov.sim.simulation import Simulation
    from anisocov.view.drawing import dataset_rings

    ds = Simulation(load_scenario("mixed", ["simulation.duration=2"]), 0).run().dataset
    data = replay_state.replay_data(ds)
    assert np.array_equal(data.radii, ds["agent_sensing_radius"].values)
    assert len(set(data.radii.tolist())) == 2
    st0 = replay_state.state_at(data, 1.0)
    for a, (xs, ys) in enumerate(zip(st0["sectors"]["xs"], st0["sectors"]["ys"], strict=True)):
        reach = np.hypot(np.asarray(xs) - xs[0], np.asarray(ys) - ys[0]).max()
        assert reach == pytest.approx(ds["agent_sensing_radius"].values[a], rel=1e-9)
    wh = Simulation(load_scenario("warehouse", ["simulation.duration=1"]), 0).run().dataset
    rings = replay_state.replay_data(wh).rings
    assert len(rings) == len(dataset_rings(wh)) > 1
    page = tmp_path / "wh.html"
    replay.write_replay(wh, page)
    assert '"walls"' in page.read_text()  # the multi_line of the rings is on the page
