"""What every page of `anisocov view` shares (docs/view.md): Bokeh imported on first use as
one namespace (`bokeh`), text made safe for the page's HTML (`html_text`), a standalone page
with BokehJS inlined (`html_page`: it opens from disk, no server, no network), its atomic write
(`write_html_atomic`), and the error of a page that cannot be made (`ViewError`).

Used by the replay of a run (`replay`) and the page of a sweep or compare (`sweep_page`).
"""

from __future__ import annotations

import html
import os
from pathlib import Path
from typing import Any

from ..config.sections import ScenarioError


class ViewError(ScenarioError):
    """A page that cannot be made from what it was given: a damaged frame store, or a page
    over MAX_PAGE_BYTES (one message, exit status 2 on the command line; nothing written)."""


def bokeh() -> Any:
    """Bokeh's layouts, models and `figure`, imported on first use, as one untyped namespace:
    Bokeh's bundled type hints refuse valid calls (`Range1d(0.0, 1.0)`, `image(...,
    color_mapper=...)`), so the page code uses it untyped."""
    import importlib
    from types import SimpleNamespace

    layouts = importlib.import_module("bokeh.layouts")
    models = importlib.import_module("bokeh.models")
    plotting = importlib.import_module("bokeh.plotting")
    names = {k: getattr(models, k) for k in dir(models) if not k.startswith("_")}
    return SimpleNamespace(**names, column=layouts.column, row=layouts.row, figure=plotting.figure)


def html_text(value: object) -> str:
    """`value` as text that is safe inside the HTML of a page: every string that does not come from
    the page code itself (a scenario name, a file name, a sweep's labels, an error message)
    passes through here before it reaches markup (a Bokeh `Div`'s text is raw HTML).
    `html.escape` with quotes, so it is safe in an attribute too. Text that Bokeh draws itself
    (the page's `<title>`, table cells, tooltip fields, legend labels) is escaped by Bokeh and
    goes there raw, or it would show the entities."""
    return html.escape(str(value), quote=True)


def html_page(model: Any, title: str) -> str:
    """A standalone HTML page of a Bokeh model (or Document): BokehJS inlined (no CDN, no
    server)."""
    from bokeh.embed import file_html
    from bokeh.resources import INLINE

    return str(file_html(model, INLINE, title))


def write_html_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write the page atomically (`io.atomic.write_atomic`: temporary file, fsync, rename)."""
    from ..io.atomic import write_atomic

    return write_atomic(path, text)
