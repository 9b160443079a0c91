"""The options of the built-in policies: the pydantic models of their `[policy.<name>]` tables.

They live here, with the configuration, so that validating a scenario checks a policy's options
without importing the policy (its NumPy, SciPy and model code): `config.registry` names each
built-in policy's model, and each policy takes its options from it (`Options = ...`). The
meaning of every option is in the policy's docs (docs/baselines/*.md, docs/rl.md).
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class NoOptions(BaseModel):
    """A policy without options."""

    model_config = ConfigDict(extra="forbid")


class CvtOptions(BaseModel):
    """`[policy.cvt]` options (docs/baselines/cvt.md)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    period: float = Field(1.0, gt=0, description="partition and centroids recomputed every [s]")
    aim: Literal["sector", "position"] = Field(
        "sector", description="'sector': the footprint's centroid goes to the target; "
        "'position': the agent itself (textbook Lloyd)"
    )  # fmt: skip
    k_p: float = Field(1.0, gt=0, description="gain on the distance error [1/s]")
    k_theta: float = Field(2.0, gt=0, description="gain on the heading error [1/s]")
    speed_cap: float = Field(0.5, gt=0, description="|u| limit when policy.max_speed is unset")
    turn_cap: float = Field(
        1.0, gt=0, description="|omega| limit when policy.max_turn_rate is unset"
    )
    idle_share: float = Field(
        0.2, ge=0, lt=1, description="below this uncovered share of its footprint the agent "
        "goes to the nearest uncovered cell of its Voronoi cell (0: never)"
    )  # fmt: skip
    obstacle_margin: float = Field(
        0.5, ge=0, description="targets and paths keep this far beyond an obstacle's clearance [m]"
    )


class RandomOptions(BaseModel):
    """`[policy.random]` options (docs/baselines/random.md)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    speed: float = Field(0.5, gt=0, description="constant speed, capped by policy.max_speed [m/s]")
    turn_rate_hz: float = Field(
        0.1, ge=0, description="rate of the Poisson process of new random headings [1/s] (0: none)"
    )
    turn_cap: float = Field(
        1.0, gt=0, description="|omega| limit when policy.max_turn_rate is unset [rad/s]"
    )
    k_turn: float = Field(2.0, gt=0, description="gain on the heading error [1/s]")
    margin: float = Field(
        0.5, ge=0, description="the agent keeps this far from walls and clearances [m]"
    )
    bounce_agents: bool = Field(True, description="also bounce off agents perceived inside S_i")


class IsotropicOptions(BaseModel):
    """`[policy.isotropic]`: the disc's radius rule, the gains and the perturbation."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    radius_rule: Literal["range", "area", "peak"] = Field(
        "area",
        description="disc radius at equal int S: range r = R, area pi r^2 = alpha R^2, "
        "peak M = sup S of the sector",
    )
    gain: float | None = Field(
        None, gt=0, le=1e6, description="k of v = k int h' dS/dp_i; none: coverage.k_u"
    )
    k_omega: float = Field(2.0, gt=0, le=1e3, description="heading gain [1/s]")
    stuck_rate: float = Field(
        0.05, ge=0, lt=0.5, description="perturb below this fraction of h'(C*) int S"
    )
    stall_time: float = Field(5.0, gt=0, description="stall check period [s]")
    stall_distance: float = Field(
        0.25, ge=0, description="moved less than this in stall_time: stalled [m]"
    )
    pursuit_speed: float | None = Field(
        None, gt=0, le=1e3, description="speed to a perturbation target; none: "
        "supervisor.transit_speed [m/s]"
    )  # fmt: skip
    arrive: float = Field(0.5, gt=0, description="target reached within this [m]")


class LawnmowerOptions(BaseModel):
    """`[policy.lawnmower]` options."""

    model_config = ConfigDict(extra="forbid")

    cut: Literal["auto", "x", "y"] = Field(
        "auto", description="cut D into vertical ('x') or horizontal ('y') strips; "
        "'auto': across the longer side"
    )  # fmt: skip
    margin: float = Field(
        0.05, ge=0.0, lt=1.0, description="speed safety factor: v = (1 - margin) L / C*"
    )
    wall_margin: float = Field(0.3, ge=0.0, description="passes keep this from walls [m]")
    lookahead: float = Field(0.4, gt=0.0, description="pure-pursuit lookahead [m]")
    turn_rate: float | None = Field(
        None, gt=0.0, description="|omega| the policy uses [rad/s]; none: "
        "policy.max_turn_rate, else avoidance.omega_max"
    )  # fmt: skip
    transit_speed: float | None = Field(
        None, gt=0.0, description="speed to the strip start and in the mop-up [m/s]; none: "
        "supervisor.transit_speed (capped by policy.max_speed)"
    )  # fmt: skip
    obstacle_margin: float = Field(
        0.3, ge=0.0, description="detours keep this beyond an obstacle's clearance [m]"
    )
    finish: Literal["mop_up", "idle"] = Field(
        "mop_up", description="after the strip: visit cells still below C*, or stop"
    )
    scope: Literal["strip", "domain"] = Field(
        "strip", description="the mop-up visits cells of its own strip, or all of D"
    )
    standoff: float = Field(2.0, gt=0.0, description="mop-up view distance [m]")
    pattern: Literal["translate", "alternate"] = Field(
        "alternate", description="first pass directions: the same in every strip, or "
        "alternating so that neighbouring strips' boundary passes run the same way"
    )  # fmt: skip
    sync_start: bool = Field(
        False, description="hold at the strip start until every agent can be there"
    )
    stuck_time: float = Field(
        4.0, gt=0.0, description="held this long by the guard: skip ahead [s]"
    )


class OursOptions(BaseModel):
    """`[policy.ours]`: speed [m/s] (None: `policy.max_speed`, else the paper's coverage-mode
    bound); horizon T [s]; replan period [s]; turns: turn rates per speed (odd: straight
    ahead is one); completion bonus lambda; wall_margin [m]; min_gain [m^2 C*]: below it an
    agent looks for the nearest uncovered cell; gap_floor: cells above (1 - gap_floor) C*
    count as done for that search; views: with occlusion, the sub-intervals of the horizon
    whose middle pose the camera is taken to look from; seek: "travel" (the search descends a
    travel-distance field through D) or "straight"; home [m]: > 0 weighs each cell by
    exp(-|p - p_i(0)| / home), a territory around the agent's own start (0: off); share: under
    shared memory, the weight of the cells of another agent's region of the division (1: no
    division); lead [m]: the division is the Voronoi partition of the points this far ahead of
    the agents; edge, band [m]: cells at distance b from the boundary of D weigh
    1 + edge exp(-b / band) times the uncovered fraction (0: off); supervisor: the paper's
    Sec. V jumps."""

    model_config = ConfigDict(extra="forbid")
    speed: float | None = Field(default=None, gt=0)
    horizon: float = Field(default=1.0, gt=0, le=10)
    replan: float = Field(default=0.25, gt=0)
    turns: int = Field(default=7, ge=1, le=31)
    stride: int = Field(default=2, ge=1, le=5)
    bonus: float = Field(default=0.0, ge=0)
    wall_margin: float = Field(default=0.2, ge=0)
    min_gain: float = Field(default=1e-4, ge=0)
    gap_floor: float = Field(default=0.01, ge=0, lt=1)
    views: int = Field(default=2, ge=1, le=8)
    home: float = Field(default=0.0, ge=0)
    share: float = Field(default=0.5, ge=0, le=1)
    lead: float = Field(default=1.5, ge=0)
    edge: float = Field(default=8.0, ge=0)
    band: float = Field(default=1.0, gt=0)
    seek: Literal["travel", "straight"] = "travel"
    supervisor: bool = False
    avoidance: Literal["paper", "guard"] = "guard"


class LearnedOptions(BaseModel):
    """`[policy.learned]`: model, and the observation it was trained with."""

    model_config = ConfigDict(extra="forbid")

    model: str = Field(
        "", description="'' or 'dagger-ours': the shipped network; an .npz weights file; a "
        "'module:function' callable; or a saved SB3 model path"
    )  # fmt: skip
    window_half: int = Field(8, ge=1, description="W = 2 window_half + 1 window cells a side")
    window_res: float | None = Field(None, gt=0, description="window cell side [m]; none: R/half")
    max_neighbours: int = Field(4, ge=0, description="neighbour rows K")
    normalized_actions: bool = Field(
        False, description="the model speaks [-1, 1]^2 (an env made with normalize_actions=True)"
    )


__all__ = [
    "CvtOptions",
    "IsotropicOptions",
    "LawnmowerOptions",
    "LearnedOptions",
    "NoOptions",
    "OursOptions",
    "RandomOptions",
]
