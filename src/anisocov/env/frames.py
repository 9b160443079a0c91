"""The frames the learning environments render (`render_mode="rgb_array"`): the static parts of a
result dataset that the map figures draw, and one montage panel of Fig. 5 drawn from them.

Shared by the PettingZoo env (`parallel`, one world hosted in the loop) and the batched vector
env (`batched`, B worlds in arrays), so that neither imports the other (the batched env must
not need PettingZoo).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..model.geometry import FloatArray
from ..world.setup import Setup


def frame_dataset(
    su: Setup, in_domain: np.ndarray | None = None, obstacles: FloatArray | None = None
) -> Any:
    """The static parts of a result dataset the map figures draw (grid, D, obstacles, polygons,
    sectors) for the setup `su`; `in_domain` (ny, nx) bool and `obstacles` (K, 3) [x, y, r]
    replace the setup's (a batched world with seeded obstacles has its own)."""
    import xarray as xr

    from ..sim.result import polygon_variables

    g = su.grid
    dom = g.in_domain if in_domain is None else np.asarray(in_domain).reshape(g.ny, g.nx)
    obs = su.obstacles if obstacles is None else np.asarray(obstacles, dtype=float)
    data: dict[str, Any] = {
        "in_domain": (("y", "x"), dom.astype(np.int8)),
        "agent_sensing_radius": (("agent",), su.team.radius),
        "agent_half_angle": (("agent",), su.team.half_angle),
        "obstacle_x": (("obstacle",), obs[:, 0]),
        "obstacle_y": (("obstacle",), obs[:, 1]),
        "obstacle_radius": (("obstacle",), obs[:, 2]),
    }
    if su.shapes is not None:
        data.update(polygon_variables(su.shapes))
    if su.c_star_map is not None:
        data["c_star"] = (("y", "x"), su.c_star_map)
    coords = {
        "x": g.x0 + (np.arange(g.nx) + 0.5) * g.cell,
        "y": g.y0 + (np.arange(g.ny) + 0.5) * g.cell,
    }
    return xr.Dataset(data, coords=coords, attrs={"c_star": su.loop.c_star, "cell": g.cell})


def frame(ds: Any, level: FloatArray, poses: FloatArray) -> np.ndarray:
    """(H, W, 3) uint8: the coverage level Q (ny, nx) of `ds`'s grid with the agents at `poses`
    (N, 3) and their sectors (`view.montage.render_state`, offscreen)."""
    from ..view.montage import render_state

    return render_state(ds, level, poses)


__all__ = ["frame", "frame_dataset"]
