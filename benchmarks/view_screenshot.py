"""The replay page of the paper run at t = 50 s, as the README shows it, and the page sizes of
docs/view.md.

    python benchmarks/view_screenshot.py            # docs/img/view_paper_t50.png, the table
                                                    # and docs/img/view_paper_t110_trail30.png
    python benchmarks/view_screenshot.py --no-shot  # the size table only

Runs `anisocov run paper --view` (600 s, seed 0) into a temporary directory, prints the size of
view.html with the run's frames and with the snapshots only (`anisocov view` on the same run
without frames.nc), and of a compare page, then opens the replay in Debian's headless Chromium
through Playwright (`executable_path`; `apt-get install chromium`, `pip install playwright`),
moves the time slider to 50 s and writes the screenshot; then a second one at 110 s with
"recent trail only" (the last 30 s) ticked (issue 28: the whole trails clutter the map by then).
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from anisocov.cli import main

IMG = Path(__file__).resolve().parents[1] / "docs" / "img" / "view_paper_t50.png"
IMG_TRAIL = IMG.with_name("view_paper_t110_trail30.png")


def _mb(p: Path) -> str:
    return f"{p.stat().st_size / 1e6:.2f} MB"


def screenshot(page: Path, out: Path, t: float = 50.0, trail_s: float | None = None) -> None:
    from playwright.sync_api import sync_playwright

    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        raise SystemExit("no chromium: apt-get install chromium")
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=exe, args=["--no-sandbox"])
        tab = browser.new_page(viewport={"width": 1320, "height": 900})
        errors: list[str] = []
        tab.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        tab.goto(page.resolve().as_uri())
        tab.wait_for_function("() => window.Bokeh && Bokeh.index.roots.length > 0", timeout=60_000)
        tab.evaluate(f"() => {{ Bokeh.documents[0].get_model_by_name('time_slider').value = {t} }}")
        if trail_s is not None:  # "recent trail only", the last trail_s seconds
            tab.evaluate(
                "() => { const d = Bokeh.documents[0];"
                f" d.get_model_by_name('trail_seconds').value = {trail_s};"
                " d.get_model_by_name('trail_recent').active = true; }"
            )
        tab.wait_for_timeout(800)
        print(tab.evaluate("() => Bokeh.documents[0].get_model_by_name('status').text"))
        out.parent.mkdir(parents=True, exist_ok=True)
        tab.screenshot(path=str(out), full_page=True)
        browser.close()
    if errors:
        raise SystemExit(f"console errors: {errors}")
    print(f"wrote {out}")


def run(shot: bool = True) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "paper"
        clock = time.perf_counter()
        if main(["run", "paper", "--seed", "0", "--view", "--no-figures", "--quiet",
                 "--out", str(out)]) != 0:  # fmt: skip
            raise SystemExit("anisocov run failed")
        print(f"run --view: {time.perf_counter() - clock:.1f} s wall")
        rows = [("paper, 600 s, run --view (200 frames + 15 snapshots)", _mb(out / "view.html"))]
        rows.append(("  its frames.nc", _mb(out / "frames.nc")))
        bare = Path(tmp) / "snapshots-only"
        bare.mkdir()
        shutil.copy(out / "result.nc", bare / "result.nc")
        if main(["view", str(bare)]) != 0:
            raise SystemExit("anisocov view failed")
        rows.append(("paper, 600 s, snapshots only (anisocov view of result.nc)",
                     _mb(bare / "view.html")))  # fmt: skip
        print("\n| page | size |\n|---|---|")
        for what, size in rows:
            print(f"| {what} | {size} |")
        if shot:
            screenshot(out / "view.html", IMG)
            screenshot(out / "view.html", IMG_TRAIL, t=110.0, trail_s=30.0)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--no-shot", action="store_true", help="the size table only")
    run(shot=not ap.parse_args().no_shot)
