"""Per-cell coverage targets C*(p): priorities (issue 13; docs/priority.md).

The paper's satisfactory level C* is one number; here it may vary over the domain. Every place
that reads C* reads C*(p) instead: the errors (5), (6), the integrals (18) of the law, the
covered fraction (cells of D with Q >= C*(p)), the supervisor's cost (23) and the bound. With no
map the target is the constant `coverage.c_star` and every result is bit-identical to before.

A map comes from the scenario's `[priority]` section, in one of two ways:

- presets, applied in order to a background `base` (default `coverage.c_star`):
  ``gaussian`` (x, y, sigma, peak) adds peak exp(-|p - c|^2 / (2 sigma^2)); ``ramp`` (axis,
  start, end, rise) adds rise clip((s - start) / (end - start), 0, 1) with s the cell centre's
  coordinate on `axis`; ``band`` (axis, start, end, level) sets C* = level where
  start <= s < end; ``zone`` sets C* = level inside a rectangle (x0, y0, x1, y1) or a circle
  (x, y, radius). Adding presets add, setting presets overwrite what came before.
- an array file resampled to the grid: a PNG image (greyscale g in [0, 1] scaled to
  low + g (high - low); row 0 is the top of the picture, y = height), a NumPy `.npy` array or a
  NetCDF variable (xarray) whose values are C* levels as they are (row 0 at y = 0, the grid's
  own layout; a NetCDF variable on dims (y, x) with 1-D coordinates is placed by them, in m).

Resampling rule: the (my, mx) samples are taken as cell-centred values over the domain
[0, W] x [0, H] (sample (r, c) at x = (c + 1/2) W / mx, y = (r + 1/2) H / my, unless NetCDF
coordinates say otherwise) and interpolated bilinearly at the grid's cell centres
(`scipy.interpolate.RegularGridInterpolator`); centres beyond the outermost samples take the
value at the edge (clamped). An array that already has the grid's shape is used as it is.

Pure functions of the scenario sections; nothing here holds state. `ValueError` messages name
the key and what is allowed; the scenario validator turns them into one `ScenarioError`.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..model.coverage import Grid
from ..model.geometry import FloatArray

ASPECT_TOLERANCE = 0.05
"""A map array whose aspect ratio (columns : rows) differs from the domain's by more than this
fraction is refused: stretching it over the domain would distort it."""

MAX_TARGET = 1e6
"""Largest C*(p) of a map: the bound of `coverage.c_star` (larger levels overflow the cubes of
the errors (5), (6) and the squares of the gain bound)."""

IMAGE_SUFFIXES = (".png",)
ARRAY_SUFFIXES = (".npy",)
NETCDF_SUFFIXES = (".nc", ".nc4", ".netcdf")


def has_map(scn: Any) -> bool:
    """Does the scenario give a per-cell target (presets or a file)?"""
    p = scn.priority
    return bool(p.presets) or p.file is not None


def target_map(scn: Any, grid: Grid) -> FloatArray | None:
    """C*(p) on the grid: (ny, nx) float64 [coverage level units], or None when the scenario
    gives no map (the target is then the constant `coverage.c_star`). Raises ValueError for
    a map that cannot be used (the message names the key)."""
    if not has_map(scn):
        return None
    p = scn.priority
    if p.file is not None:
        cmap = _from_file(scn, grid)
    else:
        cmap = preset_map(p.presets, grid, _base(scn))
    check_map(cmap, "priority.file" if p.file is not None else "priority.presets")
    return cmap


def _base(scn: Any) -> float:
    b = scn.priority.base
    return float(scn.coverage.c_star if b is None else b)


def domain_grid(scn: Any) -> Grid:
    """The open grid of the scenario's domain rectangle (no obstacles): where a map lives."""
    d = scn.domain
    return Grid.rectangle(d.width, d.height, d.cell)


@functools.lru_cache(maxsize=32)
def _max_cached(priority: Any, domain: Any, coverage: Any, limits: Any) -> float:
    class _Scn:  # the four sections the map depends on
        pass

    s = _Scn()
    s.priority, s.domain, s.coverage = priority, domain, coverage  # type: ignore[attr-defined]
    s.limits = limits  # type: ignore[attr-defined]
    cmap = target_map(s, domain_grid(s))
    return float(coverage.c_star) if cmap is None else float(cmap.max())


def max_target(scn: Any) -> float:
    """max_p C*(p) over the domain (`coverage.c_star` without a map): the C* of the bounds that
    hold for every cell (Theorem 2's k_av, the coverage speed limits): h'(C*(p) - Q) <=
    3 C*(p)^2 <= 3 max C*^2 for Q >= 0."""
    if not has_map(scn):
        return float(scn.coverage.c_star)
    return _max_cached(scn.priority, scn.domain, scn.coverage, scn.limits)


def flat_target(setup: Any) -> float | FloatArray:
    """C* of a set-up as (ny*nx,) per-cell targets over the flat grid, or the constant C*
    (what a policy compares a flat level with: `level < flat_target(setup)`)."""
    cmap = setup.c_star_map
    return setup.loop.c_star if cmap is None else cmap.ravel()


def peak_target(setup: Any) -> float:
    """max_p C*(p) of a set-up (the constant C* without a map): for rates and speeds that must
    be enough on every cell."""
    cmap = setup.c_star_map
    return setup.loop.c_star if cmap is None else float(cmap.max())


def check_values(arr: FloatArray, key: str) -> None:
    """Refuse NaN or infinite values and values above MAX_TARGET (whose cubes and squares in
    the errors and the gain bound would overflow)."""
    if not np.all(np.isfinite(arr)):
        raise ValueError(
            f"{key}: the priority map has NaN or infinite values; C*(p) must be finite"
        )
    if arr.size and arr.max() > MAX_TARGET:
        r, c = np.unravel_index(int(np.argmax(arr)), arr.shape)
        raise ValueError(
            f"{key}: the priority map has values up to {arr.max():.6g} (at row {r}, column "
            f"{c}); C*(p) must be at most {MAX_TARGET:g}, as coverage.c_star"
        )


def check_map(cmap: FloatArray, key: str) -> None:
    """Refuse NaN, infinite, too large (> MAX_TARGET) or negative targets, and a map that is
    zero everywhere."""
    check_values(cmap, key)
    if cmap.min() < 0.0:
        r, c = np.unravel_index(int(np.argmin(cmap)), cmap.shape)
        raise ValueError(
            f"{key}: the priority map has negative values (min {cmap.min():.6g} at cell "
            f"row {r}, column {c}); C*(p) must be >= 0"
        )
    if cmap.max() <= 0.0:
        raise ValueError(f"{key}: the priority map is zero everywhere; some C*(p) must be > 0")


# ------------------------------------------------------------------------------- presets


def preset_map(presets: Any, grid: Grid, base: float) -> FloatArray:
    """C*(p) of a list of presets applied in order to the constant `base`: (ny, nx)."""
    gx, gy = np.meshgrid(grid.xs, grid.ys)
    out = np.full((grid.ny, grid.nx), float(base))
    for pr in presets:
        kind = pr.kind
        if kind == "gaussian":
            r2 = (gx - pr.x) ** 2 + (gy - pr.y) ** 2
            out += pr.peak * np.exp(-r2 / (2.0 * pr.sigma**2))
        elif kind == "ramp":
            s = gx if pr.axis == "x" else gy
            out += pr.rise * np.clip((s - pr.start) / (pr.end - pr.start), 0.0, 1.0)
        elif kind == "band":
            s = gx if pr.axis == "x" else gy
            out[(s >= pr.start) & (s < pr.end)] = pr.level
        elif kind == "zone":
            if pr.radius is not None:
                inside = (gx - pr.x) ** 2 + (gy - pr.y) ** 2 < pr.radius**2
            else:
                inside = (gx >= pr.x0) & (gx < pr.x1) & (gy >= pr.y0) & (gy < pr.y1)
            out[inside] = pr.level
        else:  # the scenario schema admits only the kinds above
            raise ValueError(f"unknown priority preset kind {kind!r}")
    return out


# --------------------------------------------------------------------------------- files


def _from_file(scn: Any, grid: Grid) -> FloatArray:
    """The map of `priority.file`, sized by its header (`limits.max_map_cells`) before any of
    its values is read; only a regular file is opened."""
    from ..config.inputs import InputError, open_regular

    p = scn.priority
    path = Path(p.file)
    suffix = path.suffix.lower()
    allowed = IMAGE_SUFFIXES + ARRAY_SUFFIXES + NETCDF_SUFFIXES
    if suffix not in allowed:
        raise ValueError(
            f"priority.file = '{p.file}': unknown kind of file '{suffix}'; allowed: "
            f"{', '.join(allowed)}"
        )
    what = f"priority.file = '{p.file}'"
    limit = int(scn.limits.max_map_cells)
    coords: tuple[FloatArray, FloatArray] | None = None
    try:
        with open_regular(path, what) as (f, _):
            if suffix in IMAGE_SUFFIXES:
                high = scn.coverage.c_star if p.high is None else p.high
                arr = _read_image(f, what, limit, p.low, high)
            elif suffix in ARRAY_SUFFIXES:
                arr = _read_npy(f, what, limit)
            else:  # by path (the NetCDF library opens it); checked regular just now
                arr, coords = _read_netcdf(path, p.variable, what, limit)
    except (_MapError, InputError):
        raise
    except Exception as err:  # unreadable: a broken PNG, a pickled .npy, not NetCDF, ...
        raise ValueError(f"{what} cannot be read: {err}") from None
    arr = np.asarray(arr)
    if arr.dtype.kind not in "biuf":
        raise ValueError(f"{what}: the array holds {arr.dtype} values; numbers are needed")
    arr = arr.astype(np.float64)
    check_values(arr, what)
    return resample(arr, grid, what, coords)


class _MapError(ValueError):
    """A map file that was read but holds something unusable (the message says what)."""


def _check_cells(what: str, cells: int, described: str, limit: int) -> None:
    """Refuse a map of more than `limit` cells, known from its header (before it is read)."""
    if cells > limit:
        raise _MapError(
            f"{what} is {described} ({cells:,} cells); allowed: at most limits.max_map_cells = "
            f"{limit:,} (a smaller map, or raise limits.max_map_cells)"
        )


def _read_image(f: Any, what: str, limit: int, low: float, high: float) -> FloatArray:
    """An image's greyscale (luminance 0.299 R + 0.587 G + 0.114 B for colour, alpha ignored)
    in [0, 1], scaled to [low, high], flipped so that row 0 is y = 0 (the picture's bottom).

    The pixel count comes from the PNG header (Pillow opens lazily) and is checked against
    `limit` before anything is decoded; Pillow's own decompression-bomb check stays on (its
    warning counts as a refusal)."""
    import warnings

    import matplotlib.image as mpimg  # a reader only: no figure, no backend
    from PIL import Image, PngImagePlugin

    with PngImagePlugin.PngImageFile(f) as im:  # reads the header, decodes nothing
        width, height = im.size
    _check_cells(what, width * height, f"a {width:,} x {height:,} pixel image", limit)
    f.seek(0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", Image.DecompressionBombWarning)
        with Image.open(f, formats=["PNG"]):  # Pillow's check (matplotlib's reader skips it)
            pass
    f.seek(0)
    img = np.asarray(mpimg.imread(f, format="png"), dtype=np.float64)  # the decoder as before
    if img.dtype.kind == "f" and img.size and img.max() > 1.0:  # 16-bit or unnormalised data
        img = img / 255.0 if img.max() <= 255.0 else img / 65535.0
    if img.ndim == 3 and img.shape[2] in (3, 4):
        img = 0.299 * img[..., 0] + 0.587 * img[..., 1] + 0.114 * img[..., 2]
    elif img.ndim == 3 and img.shape[2] == 2:  # grey + alpha
        img = img[..., 0]
    if img.ndim != 2:
        raise _MapError(f"{what}: an image of shape {img.shape} is not 2-D")
    return low + img[::-1] * (high - low)


def _read_npy(f: Any, what: str, limit: int) -> np.ndarray:
    """A `.npy` array, its shape and dtype taken from the header and checked against `limit`
    before the data is read (no pickles)."""
    fmt = np.lib.format
    version = fmt.read_magic(f)
    if version == (1, 0):
        shape, _, dtype = fmt.read_array_header_1_0(f)
    elif version == (2, 0):
        shape, _, dtype = fmt.read_array_header_2_0(f)
    else:
        raise _MapError(f"{what}: .npy format version {version} is not supported (1.0, 2.0)")
    if dtype.hasobject:
        raise _MapError(f"{what}: the array holds Python objects; numbers are needed")
    _check_cells(what, math.prod(shape), f"an array of shape {tuple(shape)}", limit)
    f.seek(0)
    return fmt.read_array(f, allow_pickle=False)


def _read_netcdf(
    path: Path, variable: str | None, what: str, limit: int
) -> tuple[FloatArray, tuple[FloatArray, FloatArray] | None]:
    """A 2-D NetCDF variable as (rows = y, cols = x) and its (y, x) coordinates when it has
    1-D ones on dims named y and x. The file is opened lazily (no index is built, so no
    coordinate is read) and the variable's declared shape is checked against `limit` before
    its values are loaded."""
    import xarray as xr

    with xr.open_dataset(path, create_default_indexes=False) as ds:
        if variable is None:
            names = [str(v) for v in ds.data_vars if ds[v].ndim == 2]
            if "c_star" in ds.data_vars:
                variable = "c_star"
            elif len(names) == 1:
                variable = names[0]
            else:
                raise _MapError(
                    f"{what} has {len(names)} 2-D variables "
                    f"({', '.join(names) or 'none'}); name one with priority.variable"
                )
        if variable not in ds.data_vars:
            raise _MapError(
                f"priority.variable = '{variable}' is not in '{path}' (variables: "
                f"{', '.join(str(v) for v in ds.data_vars)})"
            )
        lazy = ds[variable]
        shape = tuple(int(n) for n in lazy.shape)
        _check_cells(
            what, math.prod(shape), f"a file whose variable '{variable}' has shape {shape}", limit
        )
        da = lazy.load()
    if da.ndim != 2:
        raise _MapError(
            f"priority.variable = '{variable}' has dims {da.dims}; a 2-D (y, x) map is needed"
        )
    if set(da.dims) == {"x", "y"}:
        da = da.transpose("y", "x")
        if "x" in da.coords and "y" in da.coords:
            return da.values, (
                np.asarray(da["y"].values, dtype=float),
                np.asarray(da["x"].values, dtype=float),
            )
    return da.values, None


def resample(
    arr: FloatArray,
    grid: Grid,
    what: str = "priority map",
    coords: tuple[FloatArray, FloatArray] | None = None,
) -> FloatArray:
    """A (my, mx) array on the grid's (ny, nx) cell centres by the module's rule (bilinear,
    clamped at the edges; the same shape: unchanged). coords: the samples' (y, x) positions
    [m] (default: cell-centred over the domain rectangle)."""
    from scipy.interpolate import RegularGridInterpolator

    if arr.ndim != 2 or min(arr.shape) < 2:
        raise ValueError(
            f"{what}: an array of shape {arr.shape} cannot be resampled; a 2-D (rows = y, "
            "columns = x) array with at least 2 samples along each axis is needed"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what}: the map has NaN or infinite values; C*(p) must be finite")
    my, mx = arr.shape
    width, height = grid.nx * grid.cell, grid.ny * grid.cell
    if coords is None:
        if (my, mx) == (grid.ny, grid.nx):
            return np.array(arr, dtype=np.float64)
        aspect = (mx / my) / (width / height)
        if abs(math.log(aspect)) > math.log1p(ASPECT_TOLERANCE):
            raise ValueError(
                f"{what}: a map of shape {arr.shape} (rows, columns) has aspect {mx / my:.4g}, "
                f"the {width:g} x {height:g} m domain {width / height:.4g}; stretching it would "
                f"distort it by {aspect:.3g}x (allowed: {ASPECT_TOLERANCE:.0%}); give an array "
                f"of the domain's aspect, e.g. shape ({grid.ny}, {grid.nx})"
            )
        ys = grid.y0 + (np.arange(my) + 0.5) * height / my
        xs = grid.x0 + (np.arange(mx) + 0.5) * width / mx
    else:
        ys, xs = coords
        if ys.shape != (my,) or xs.shape != (mx,):
            raise ValueError(f"{what}: coordinates do not match the map's shape {arr.shape}")
        if ys[0] > ys[-1]:
            ys, arr = ys[::-1], arr[::-1]
        if xs[0] > xs[-1]:
            xs, arr = xs[::-1], arr[:, ::-1]
        if np.any(np.diff(ys) <= 0) or np.any(np.diff(xs) <= 0):
            raise ValueError(f"{what}: coordinates must be strictly monotonic")
    interp = RegularGridInterpolator((ys, xs), arr, method="linear")
    gy, gx = np.meshgrid(
        np.clip(grid.ys, ys[0], ys[-1]), np.clip(grid.xs, xs[0], xs[-1]), indexing="ij"
    )
    out: FloatArray = interp(np.stack([gy, gx], axis=-1))
    return out


__all__ = [
    "ASPECT_TOLERANCE",
    "MAX_TARGET",
    "check_map",
    "check_values",
    "domain_grid",
    "flat_target",
    "has_map",
    "max_target",
    "peak_target",
    "preset_map",
    "resample",
    "target_map",
]
