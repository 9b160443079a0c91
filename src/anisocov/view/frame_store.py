"""The coverage frames of a replay: the quantisation of the coverage level to one byte a cell
(`quantise` / `dequantise`: code c stands for c / LEVELS * C*, OUTSIDE for a cell outside D)
and the frame store that `anisocov run --view` keeps beside result.nc (FRAMES_FILE,
`frames_dataset`, `save_frames`, `load_frames`, checked by `check_frames`; docs/view.md).

A damaged or foreign file where the store should be is refused with `ViewError`, naming the
file and what to do (`FRAMES_FIX`): a page without the frames it was made to show would look
whole and is not.
"""

from __future__ import annotations

import logging
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..model.geometry import FloatArray
from .pages import ViewError
from .replay_size import megabytes, page_limit

if TYPE_CHECKING:
    import xarray as xr

FRAMES_FILE = "frames.nc"
"""The coverage frames `anisocov run --view` keeps for the replay (quantised, one byte a cell)."""
FRAMES_PER_RUN = 200
"""Coverage frames `anisocov run --view` records: one every duration / FRAMES_PER_RUN."""

LEVELS = 254
"""Quantisation levels of Q / C* in [0, 1]: code c stands for c / LEVELS * C*."""
OUTSIDE = 255
"""Code of a cell outside D (drawn grey)."""

log = logging.getLogger("anisocov.view.replay")

# ------------------------------------------------------------------------ quantisation


def quantise(q: Any, c_star: float, in_domain: Any = None) -> np.ndarray:
    """Coverage level Q -> uint8 codes of the same shape: round(clip(Q / C*, 0, 1) * LEVELS);
    cells outside D (in_domain == 0) and non-finite values get OUTSIDE. Q > C* saturates at
    LEVELS (drawn yellow, as Fig. 5 clips it). Within [0, C*] the round trip through
    `dequantise` is off by at most C* / (2 LEVELS)."""
    if not (math.isfinite(c_star) and c_star > 0):
        raise ValueError(f"c_star must be a finite number > 0, got {c_star}")
    qa = np.asarray(q, dtype=float)
    bad = ~np.isfinite(qa)
    if in_domain is not None:
        bad |= np.broadcast_to(np.asarray(in_domain) == 0, qa.shape)
    codes = np.rint(np.clip(np.where(bad, 0.0, qa) / c_star, 0.0, 1.0) * LEVELS).astype(np.uint8)
    codes[bad] = OUTSIDE
    return codes


def dequantise(codes: Any, c_star: float) -> FloatArray:
    """uint8 codes of `quantise` -> Q (float), NaN for OUTSIDE."""
    c = np.asarray(codes, dtype=np.uint8)
    q = c.astype(float) * (c_star / LEVELS)
    q[c == OUTSIDE] = np.nan
    return q


# ------------------------------------------------------------------------- frame store


def frames_dataset(times: Any, levels: Any, c_star: float, in_domain: Any = None) -> xr.Dataset:
    """The frame store of `anisocov run --view` (FRAMES_FILE): `coverage_frames(frame, y, x)`
    as uint8 codes of `quantise` (Q = code / 254 C*, 255 outside D) at `frame_time` [s]."""
    import xarray as xr

    codes = quantise(np.asarray(levels, dtype=float), c_star, in_domain)
    return xr.Dataset(
        {
            "coverage_frames": (
                ("frame", "y", "x"),
                codes,
                {
                    "long_name": "coverage level Q quantised: Q = code / 254 * c_star; 255 "
                    "outside D",
                    "units": "1",
                },
            )
        },
        coords={"frame_time": (("frame",), np.asarray(times, dtype=float), {"units": "s"})},
        attrs={"c_star": float(c_star), "levels": LEVELS, "outside_code": OUTSIDE},
    )


def save_frames(frames: xr.Dataset, path: str | os.PathLike[str]) -> Path:
    """Write a frame store (`frames_dataset`) as compressed NetCDF-4, atomically
    (`io.atomic.write_atomic`)."""
    from ..io.atomic import write_atomic

    enc: dict[str, dict[str, Any]] = {str(k): {"_FillValue": None} for k in frames.variables}
    enc["coverage_frames"].update(zlib=True, complevel=4)
    return write_atomic(
        path, lambda tmp: frames.to_netcdf(tmp, engine="netcdf4", format="NETCDF4", encoding=enc)
    )


FRAMES_FIX = (  # what to do with a frame store that cannot be read, said with its refusal
    "move it away to view the run's snapshots only, or make it again with `anisocov run --view`"
)


def check_frames(
    frames: xr.Dataset, ny: int | None = None, nx: int | None = None, where: str | None = None
) -> None:
    """ViewError unless `frames` is a frame store (`frames_dataset`), of an ny x nx grid when
    given: `coverage_frames(frame, y, x)`, uint8 codes or float levels, at finite
    `frame_time`s. `where` names it in the message (default: the file it was read from)."""
    where = where or str(frames.encoding.get("source") or "the frame store")
    if "coverage_frames" not in frames or "frame_time" not in frames:
        raise ViewError(f"{where} is not a frame store of `anisocov run --view` (no "
                        "coverage_frames and frame_time)")  # fmt: skip
    var = frames["coverage_frames"]
    shape = dict(zip(var.dims, var.shape, strict=True))
    if var.dims != ("frame", "y", "x"):
        raise ViewError(f"{where}: coverage_frames has dimensions {var.dims}, not (frame, y, x)")
    if ny is not None and (shape["y"], shape["x"]) != (ny, nx):
        raise ViewError(
            f"{where} holds frames of {shape['y']} x {shape['x']} cells; the run's grid is "
            f"{ny} x {nx}"
        )
    if var.dtype != np.uint8 and var.dtype.kind != "f":
        raise ViewError(f"{where}: coverage_frames is {var.dtype}; uint8 codes or floats only")
    t = np.asarray(frames["frame_time"].values)
    if t.shape != (shape["frame"],) or t.dtype.kind not in "iuf" or not np.isfinite(t).all():
        raise ViewError(f"{where}: frame_time must be one finite time [s] per frame")


def load_frames(path: str | os.PathLike[str], max_bytes: int | None = None) -> xr.Dataset | None:
    """The frame store at path, or None when there is none. A file there that cannot be read
    or is not a frame store (`check_frames`) is refused with ViewError, naming the file and
    what to do: a page without the frames it was made to show would look whole and is not.
    Of a store whose codes alone exceed max_bytes (default MAX_PAGE_BYTES), only frames evenly
    spaced up to that size are read (the page would thin them anyway)."""
    import xarray as xr

    p = Path(path)
    if not p.exists():
        return None
    fix = FRAMES_FIX
    if not p.is_file():
        raise ViewError(f"{p} is not a regular file: {fix}")
    limit = page_limit(max_bytes)
    try:
        with xr.open_dataset(p, engine="netcdf4", decode_times=False, mask_and_scale=False) as f:
            check_frames(f, where=str(p))
            n, ny, nx = f["coverage_frames"].shape
            per = ny * nx * f["coverage_frames"].dtype.itemsize
            if n > 1 and n * per > limit:
                keep = np.unique(np.linspace(0, n - 1, max(1, limit // per)).round().astype(int))
                log.warning("view: %s holds %d frames of %d x %d cells; reading %d of them "
                            "(page limit %s)", p, n, ny, nx, keep.size,
                            megabytes(limit))  # fmt: skip
                loaded = f.isel(frame=keep).load()
            else:
                loaded = f.load()
    except ViewError as err:
        raise ViewError(f"{err}: {fix}") from None
    except Exception as err:  # netCDF4/HDF5/xarray raise several types for a damaged file
        first = (str(err).strip().splitlines() or [""])[0]
        raise ViewError(
            f"{p} is not a readable frame store ({type(err).__name__}: {first}): {fix}"
        ) from None
    loaded.encoding["source"] = str(p)
    return loaded
