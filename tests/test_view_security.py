"""What a page may hold (issue 24, items 6 and 9): no string of a run, sweep or compare
directory runs as script in its page, a damaged frame store is refused, a replay has a size
bound, and compare.md names the runs' real length.

The sweep and compare pages are made from real (tiny) runs with markup in every field a user
controls: the scenario's file name, its `name` and `description`, the sweep's `name`,
`description` and `set`, `[vary]` values (scenario keys and policy options, valid and not), and
an edited `sweep.json` (base, keys, configurations, policy names). Each payload, if it ran,
would push its number onto `window.__x`; in Chromium none may, and each must show as the
literal text it is. The same pages are also checked without a browser: the markup of every
Bokeh `Div` and table title (raw HTML in BokehJS) has none of the payload's tags.
"""

from __future__ import annotations

import json
import re
import shutil
from html import unescape
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_view import Page, _chromium

from anisocov.cli import main
from anisocov.view import frame_store, replay, replay_size, replay_state

X = "(window.__x=window.__x||[]).push({n})"


def img(n: int) -> str:
    return f"<img src=x onerror={X.format(n=n)}>"


def script(n: int) -> str:
    return f"<script>{X.format(n=n)}</script>"


def closing(n: int) -> str:  # out of Bokeh's JSON script block, then a script
    return f"</script><script>{X.format(n=n)}</script>"


def attr(n: int) -> str:  # out of an attribute, then an element
    return f"\"'><svg onload={X.format(n=n)}>"


def _toml(s: str) -> str:
    return json.dumps(s)  # a JSON string is a TOML basic string


FILE_PAYLOAD = img(1)  # a file name has no '/'
SCENARIO = f"name = {_toml(img(2))}\ndescription = {_toml(script(3) + attr(4))}\n"
SHORT = ["simulation.duration=2", "domain.cell=0.5"]


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A scenario (every other key the paper's) whose file name, name and description are
    markup."""
    f = tmp_path_factory.mktemp("xss") / f"{FILE_PAYLOAD}.toml"
    f.write_text(SCENARIO, encoding="utf-8")
    return f


@pytest.fixture(scope="module")
def compare_dir(scenario_file: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("xss") / "compare"
    args = ["compare", str(scenario_file), "--policies", "paper,lawnmower", "--seeds", "1",
            "--scheduler", "synchronous", "--no-figures", "--quiet", "--out", str(out)]  # fmt: skip
    for s in SHORT:
        args += ["--set", s]
    assert main(args) == 0
    assert main(["view", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def sweep_dir(scenario_file: Path) -> Path:
    """A sweep of that scenario: valid configurations named by markup and failed ones whose
    invalid values (a scenario key's, a policy option's) are markup."""
    spec = scenario_file.parent / "xss-sweep.toml"
    fixed = [*SHORT, "policy.name=lawnmower", f"description={img(20)}"]
    spec.write_text(
        f"name = {_toml(img(21))}\ndescription = {_toml(script(22))}\n"
        f"base = {_toml(scenario_file.name)}\nset = {json.dumps(fixed)}\nseeds = [0]\n"
        "[vary]\n"
        f"name = {json.dumps([img(23), closing(24)])}\n"
        f'"policy.lawnmower.cut" = {json.dumps(["x", attr(25) + img(26)])}\n',
        encoding="utf-8",
    )
    out = scenario_file.parent / "sweep"
    rc = main(["sweep", str(spec), "--scheduler", "synchronous", "--quiet", "--out", str(out)])
    assert rc == 1  # the configurations with the invalid cut failed, as they should
    assert main(["view", str(out)]) == 0
    return out


def _edited(src: Path, dst: Path, edit: Any) -> Path:
    """A copy of a sweep directory with its sweep.json edited by `edit(plan)`, and its page."""
    shutil.copytree(src, dst)
    plan = json.loads((dst / "sweep.json").read_text(encoding="utf-8"))
    edit(plan)
    (dst / "sweep.json").write_text(json.dumps(plan), encoding="utf-8")
    (dst / replay.VIEW_FILE).unlink(missing_ok=True)
    assert main(["view", str(dst)]) == 0
    return dst


def _edit_compare(plan: dict[str, Any]) -> None:
    plan["spec"]["base"] = plan["base"] = attr(30) + img(31)
    for cfg, name in zip(plan["configurations"], [img(32), closing(33)], strict=True):
        cfg["policy.name"] = name


def _edit_sweep(plan: dict[str, Any]) -> None:
    plan["spec"]["base"] = plan["base"] = f"{closing(40)}/{img(45)}"
    plan["keys"] = [img(41) if k == "name" else k for k in plan["keys"]]
    for j, cfg in enumerate(plan["configurations"]):
        cfg[img(41)] = script(42 + j)
        del cfg["name"]


@pytest.fixture(scope="module")
def pages(
    compare_dir: Path, sweep_dir: Path, tmp_path_factory: pytest.TempPathFactory
) -> dict[str, Path]:
    """name -> directory whose view.html holds markup: the compare, the sweep, and a copy
    of each with an edited sweep.json."""
    root = tmp_path_factory.mktemp("xss-edited")
    return {
        "compare": compare_dir,
        "sweep": sweep_dir,
        "compare-edited": _edited(compare_dir, root / "compare", _edit_compare),
        "sweep-edited": _edited(sweep_dir, root / "sweep", _edit_sweep),
    }


def _expected_texts(name: str, where: Path) -> list[str]:
    """Payloads that the page shows as text: in its title and table (and so in its tooltips)."""
    from anisocov.study.sweep_view import sweep_view_data

    data = sweep_view_data(where, with_bound=False)
    return [data.title, *data.table["label"]]


# ---------------------------------------------------------------------- without a browser


class _Markup(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: set[str] = set()
        self.text = ""

    def handle_starttag(self, tag: str, attrs: Any) -> None:
        self.tags.add(tag)

    def handle_data(self, data: str) -> None:
        self.text += data


def _models(page: str) -> list[dict[str, Any]]:
    """Every model of the page's document (Bokeh's JSON script block, HTML-unescaped as
    BokehJS reads it)."""
    blocks = re.findall(r'<script type="application/json"[^>]*>(.*?)</script>', page, re.S)
    assert len(blocks) == 1
    out: list[dict[str, Any]] = []

    def walk(o: Any) -> None:
        if isinstance(o, dict):
            if o.get("type") == "object" and "name" in o:
                out.append(o)
            for v in o.values():
                walk(v)
        elif isinstance(o, list):
            for v in o:
                walk(v)

    walk(json.loads(unescape(blocks[0])))
    return out


def _markup_of(page: str) -> list[_Markup]:
    """The parsed markup of every string BokehJS renders as HTML: Div texts, column titles."""
    found = []
    for m in _models(page):
        a = m.get("attributes", {})
        text = a.get("text") if m["name"] == "Div" else a.get("title") if m["name"] == (
            "TableColumn") else None  # fmt: skip
        if isinstance(text, str):
            p = _Markup()
            p.feed(text)
            p.close()
            found.append(p)
    return found


@pytest.mark.parametrize("name", ["compare", "sweep", "compare-edited", "sweep-edited"])
def test_page_html_holds_the_payloads_only_as_text(name: str, pages: dict[str, Path]) -> None:
    where = pages[name]
    page = (where / replay.VIEW_FILE).read_text(encoding="utf-8")
    markup = _markup_of(page)
    assert markup, "the page has no Div"
    for m in markup:  # the page's own tags only
        assert m.tags <= {"h3", "p"}, f"{name}: markup from the data: {m.tags - {'h3', 'p'}}"
    # the title (with the scenario's file name or the edited base) is the header's text
    title = _expected_texts(name, where)[0]
    assert any(title in m.text for m in markup)
    assert "<" in title  # a payload is in it
    # the page's <title> is that text, escaped
    (head,) = re.findall(r"<title>(.*?)</title>", page, re.S)
    assert unescape(head) == title and "<" not in head
    # and no payload is anywhere in the file as markup
    for bad in ("<img src=x", "<svg onload", "<script>(window"):
        assert bad not in page


def test_replay_html_holds_the_scenario_name_only_as_text(replay_dir: Path) -> None:
    page = (replay_dir / replay.VIEW_FILE).read_text(encoding="utf-8")
    markup = _markup_of(page)
    for m in markup:
        assert m.tags <= {"h3", "p"}
    assert any(img(2) in m.text for m in markup)  # the scenario's name, as text
    assert "<img src=x" not in page


# -------------------------------------------------------------------------- in Chromium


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


def _ran(page: Page) -> Any:
    return page.js("() => window.__x === undefined ? null : window.__x")


def _hover_band(page: Page, j: int) -> None:
    """The mouse over band j's median line at its middle sample (the vline tooltip)."""
    xy = page.js(
        """(j) => {
          const doc = Bokeh.documents[0];
          const v = Bokeh.index.get_one(doc.get_model_by_name('bands'));
          const d = doc.get_model_by_name('band_' + j).data_source.data;
          let i = Math.floor(d.t.length / 2);
          while (i > 0 && !isFinite(d.med[i])) i--;
          const r = v.canvas_view.el.getBoundingClientRect();
          return [r.left + v.frame.x_scale.compute(d.t[i]),
                  r.top + v.frame.y_scale.compute(d.med[i])];
        }""",
        j,
    )
    page.page.mouse.move(xy[0] - 3, xy[1])
    page.page.mouse.move(xy[0], xy[1], steps=3)
    page.page.wait_for_timeout(400)


@pytest.mark.parametrize("name", ["compare", "sweep", "compare-edited", "sweep-edited"])
def test_no_payload_runs_in_chromium_and_each_shows_as_text(
    name: str, pages: dict[str, Path], browser: Any, tmp_path: Path
) -> None:
    where = pages[name]
    title, *labels = _expected_texts(name, where)
    page = Page(browser, where / replay.VIEW_FILE)
    assert _ran(page) is None
    assert page.js("() => document.title") == title
    assert page.shows(title)  # the header
    for label in labels:  # the table's rows
        assert page.shows(label), label
    shown = page.js("() => Bokeh.documents[0].get_model_by_name('band_0').data_source"
                    ".data.label[0]")  # fmt: skip
    assert shown in labels
    before = page.page.get_by_text(shown).count()
    _hover_band(page, 0)  # its tooltip names the band: as text
    assert page.page.get_by_text(shown).count() > before
    assert _ran(page) is None
    page.page.screenshot(path=str(tmp_path / f"{name}.png"), full_page=True)
    assert page.errors == []


@pytest.fixture(scope="module")
def replay_dir(scenario_file: Path) -> Path:
    out = scenario_file.parent / "run"
    args = ["run", str(scenario_file), "--set", "simulation.duration=2", "--set",
            "domain.cell=0.5", "--view", "--no-figures", "--quiet", "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    return out


def test_replay_of_a_scenario_named_by_markup_in_chromium(browser: Any, replay_dir: Path) -> None:
    page = Page(browser, replay_dir / replay.VIEW_FILE)
    title = f"anisocov replay: scenario '{img(2)}', seed 0"
    assert _ran(page) is None
    assert page.js("() => document.title") == title
    assert page.shows(title)
    page.set_time(1.0)
    assert _ran(page) is None and page.errors == []


# -------------------------------------------------------------------- compare.md's length


def test_compare_md_names_the_runs_real_length(compare_dir: Path) -> None:
    import pandas as pd

    md = (compare_dir / "compare.md").read_text(encoding="utf-8")
    runs = pd.read_parquet(compare_dir / "compare_runs.parquet")
    assert set(runs["t_final"]) == {2.0}  # the compare ran 2 s
    assert "covered at 600 s" not in md and "covered at 50 s" not in md  # never reached
    assert "Runs of 2 s." in md
    header = next(line for line in md.splitlines() if line.startswith("| policy |"))
    cols = [c.strip() for c in header.strip("|").split("|")]
    assert "covered at the end, 2 s [%]" in cols
    rows = [line for line in md.splitlines() if line.startswith("| paper |")]
    cell = [c.strip() for c in rows[0].strip("|").split("|")][cols.index(
        "covered at the end, 2 s [%]")]  # fmt: skip
    final = runs.loc[runs["policy.name"] == "paper", "coverage_fraction"].to_numpy()
    assert cell.split(" ")[0] == f"{100 * float(np.median(final)):.1f}"
    sep = next(line for line in md.splitlines() if line.startswith("|---"))
    assert sep.count("|") == header.count("|")


@pytest.mark.parametrize(
    ("t_final", "columns"),
    [
        (600.0, ["covered at 50 s [%]", "covered at 600 s [%]"]),
        (100.0, ["covered at 50 s [%]", "covered at the end, 100 s [%]"]),
        (30.0, ["covered at the end, 30 s [%]"]),
    ],
)
def test_compare_md_tables_the_checkpoints_reached_and_the_end(
    compare_dir: Path, t_final: float, columns: list[str]
) -> None:
    import pandas as pd

    from anisocov.study.compare_markdown import markdown

    table = pd.read_parquet(compare_dir / "compare.parquet")
    runs = pd.read_parquet(compare_dir / "compare_runs.parquet").assign(t_final=t_final)
    final = {"paper": 0.25, "lawnmower": 0.75}  # the covered fraction at the runs' end
    runs["coverage_fraction"] = runs["policy.name"].map(final)
    meta = json.loads((compare_dir / "compare.json").read_text(encoding="utf-8"))
    md = markdown(table, meta, runs)
    header = next(line for line in md.splitlines() if line.startswith("| policy |"))
    cols = [c.strip() for c in header.strip("|").split("|")]
    assert [c for c in cols if c.startswith("covered")] == columns
    assert f"Runs of {t_final:g} s." in md
    if columns[-1].startswith("covered at the end"):
        for pol, f in final.items():
            row = next(line for line in md.splitlines() if line.startswith(f"| {pol} |"))
            cells = [c.strip() for c in row.strip("|").split("|")]
            assert len(cells) == len(cols)
            assert cells[cols.index(columns[-1])] == f"{100 * f:.1f} ({100 * f:.1f}–{100 * f:.1f})"


# ------------------------------------------------------------------- the frame store


@pytest.fixture(scope="module")
def small_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("frames") / "run"
    args = ["run", "paper", "--set", "simulation.duration=4", "--set", "domain.cell=0.5",
            "--set", "simulation.snapshot_times=[0, 2, 4]", "--view", "--no-figures",
            "--quiet", "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    return out


def _damage(kind: str, where: Path) -> None:
    f = where / frame_store.FRAMES_FILE
    if kind == "garbage":
        f.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(range(256)) * 8)
    elif kind == "truncated":
        f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    elif kind == "not-frames":  # a NetCDF file, but a result, not a frame store
        shutil.copyfile(where / "result.nc", f)
    elif kind == "other-grid":
        frame_store.save_frames(frame_store.frames_dataset([0.0, 1.0], np.zeros((2, 7, 5)), 1.0), f)
    elif kind == "directory":
        f.unlink()
        f.mkdir()


@pytest.mark.parametrize("kind", ["garbage", "truncated", "not-frames", "other-grid", "directory"])
def test_view_refuses_a_damaged_frame_store(
    kind: str, small_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    where = tmp_path / "run"
    shutil.copytree(small_run, where)
    (where / replay.VIEW_FILE).unlink()
    _damage(kind, where)
    capsys.readouterr()
    assert main(["view", str(where)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert str(where / frame_store.FRAMES_FILE) in err and "move it away" in err
    assert not (where / replay.VIEW_FILE).exists()
    # moved away, the page is made from the snapshots
    moved = where / "frames.bad"
    (where / frame_store.FRAMES_FILE).rename(moved)
    assert main(["view", str(where)]) == 0 and (where / replay.VIEW_FILE).is_file()


def test_a_large_frame_store_is_read_in_part(small_run: Path) -> None:
    full = frame_store.load_frames(small_run / frame_store.FRAMES_FILE)
    assert full is not None
    n, ny, nx = full["coverage_frames"].shape
    part = frame_store.load_frames(small_run / frame_store.FRAMES_FILE, max_bytes=10 * ny * nx)
    assert part is not None and 2 <= part.sizes["frame"] <= 10 < n
    t = part["frame_time"].values
    assert t[0] == full["frame_time"].values[0] and t[-1] == full["frame_time"].values[-1]
    k = int(np.flatnonzero(full["frame_time"].values == t[1])[0])
    assert np.array_equal(part["coverage_frames"].values[1], full["coverage_frames"].values[k])


# ---------------------------------------------------------------------- the page's size


def _sizes(data: replay_state.ReplayData) -> int:
    """page_bytes of what the page holds."""
    return replay_size.page_bytes(data.n_agents, data.times.size, len(data.pair_labels),
                           data.frame_times.size, data.frame_codes[0].size,
                           data.jumps["t"].size)  # fmt: skip


@pytest.mark.parametrize(("n_agents", "n_times"), [(1, 50), (3, 400), (40, 50), (40, 1500)])
def test_page_bytes_bounds_the_written_page(n_agents: int, n_times: int, tmp_path: Path) -> None:
    from test_plotting import make_dataset

    ds = make_dataset(n_agents=n_agents, n_times=n_times)
    data = replay_state.replay_data(ds)
    path = replay.write_replay(ds, tmp_path / "v.html")
    est = _sizes(data)
    assert path.stat().st_size <= est
    assert path.stat().st_size >= 0.25 * est  # an estimate, not a wild guess


def test_page_bytes_bounds_a_real_page_with_frames(small_run: Path) -> None:
    from anisocov.sim.result import load_result

    ds = load_result(small_run / "result.nc")
    data = replay_state.replay_data(
        ds, frame_store.load_frames(small_run / frame_store.FRAMES_FILE)
    )
    assert data.frame_kinds.count("frame") > 50
    assert (small_run / replay.VIEW_FILE).stat().st_size <= _sizes(data)


def test_a_page_over_the_limit_thins_its_instants(tmp_path: Path, caplog: Any) -> None:
    from test_plotting import JUMP_STEP, make_dataset

    ds = make_dataset(n_agents=12, n_times=3000)
    full = replay_state.replay_data(ds)
    assert full.thinned == ""
    limit = _sizes(full) - 1
    data = replay_state.replay_data(ds, max_bytes=limit)
    assert data.times.size < full.times.size and _sizes(data) <= limit
    assert "instants" in data.thinned and "page limit" in data.thinned
    t = ds["time"].values
    assert data.times[0] == t[0] and data.times[-1] == t[-1]
    jump = float(t[JUMP_STEP])  # the jump's instants stay, and so does its break
    assert jump in data.times and data.breaks[data.instant_at(jump), 2]
    assert data.frame_times.size == full.frame_times.size  # the snapshots all stay
    path = replay.write_replay(ds, tmp_path / "v.html", max_bytes=limit)
    assert path.stat().st_size <= limit
    assert "thinned" in path.read_text(encoding="utf-8")  # the page says so
    assert any("thinned" in r.getMessage() for r in caplog.records)


def test_a_page_over_the_limit_thins_its_recorded_frames(small_run: Path) -> None:
    from anisocov.sim.result import load_result

    ds = load_result(small_run / "result.nc")
    frames = frame_store.load_frames(small_run / frame_store.FRAMES_FILE)
    full = replay_state.replay_data(ds, frames)
    limit = _sizes(full) - 1
    data = replay_state.replay_data(ds, frames, max_bytes=limit)
    assert _sizes(data) <= limit and "recorded frames" in data.thinned
    assert 0 < data.frame_kinds.count("frame") < full.frame_kinds.count("frame")
    for kind in ("snapshot", "final"):
        assert data.frame_kinds.count(kind) == full.frame_kinds.count(kind)
    kept = [t for t, k in zip(full.frame_times, full.frame_kinds, strict=True) if k != "frame"]
    assert set(kept) <= set(data.frame_times.tolist())


def test_view_refuses_a_page_that_cannot_fit(
    small_run: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    where = tmp_path / "run"
    shutil.copytree(small_run, where)
    (where / replay.VIEW_FILE).unlink()
    monkeypatch.setattr(replay_size, "MAX_PAGE_BYTES", 1_000_000)  # below BokehJS itself
    capsys.readouterr()
    assert main(["view", str(where)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "page limit of 1.0 MB" in err and "MAX_PAGE_BYTES" in err and "domain.cell" in err
    assert not (where / replay.VIEW_FILE).exists()
    assert not [p for p in where.iterdir() if p.name.startswith(".view.html")]
