"""The sensors of a scenario, built in one place (Sec. II).

`sector(scn)` is the `[sensing]` camera every agent perceives with (S_i of Eq. (3) and its
rear mirror) and, by default, covers with; `coverage_sensor(scn, kind)` is the footprint the
loop deposits coverage with (Eq. (4)) for a policy of that sensor kind (`config.registry`):
the sector itself, or the disc of the isotropic baseline, whose radius gives it the sector's
int S dp (`model.sensing_disc.DiscFootprint.matching`, by `[policy.isotropic] radius_rule`).
A mixed team's per-agent sectors are `team.Team.footprints`, built by the same rule from each
group's R and alpha. Everything else receives these objects (through `setup.Setup`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..config.policy_options import IsotropicOptions
from ..model.sensing import Footprint
from ..model.sensing_disc import DiscFootprint

if TYPE_CHECKING:
    from ..config.registry import SensorKind
    from ..config.scenario import Scenario


def sector(scn: Scenario) -> Footprint:
    """The scenario-wide forward sector: radius R = sensing.radius, half-angle alpha."""
    return Footprint(scn.sensing.radius, scn.sensing.half_angle)


def disc(scn: Scenario, base: Footprint | None = None) -> DiscFootprint:
    """The disc of the sector's int S dp (the isotropic baseline's sensor), its radius by
    `[policy.isotropic] radius_rule` (docs/baselines/isotropic.md)."""
    rule = IsotropicOptions.model_validate(scn.policy.options_for("isotropic")).radius_rule
    return DiscFootprint.matching(base if base is not None else sector(scn), rule)


def coverage_sensor(
    scn: Scenario, kind: SensorKind, base: Footprint | None = None
) -> Footprint | DiscFootprint:
    """The footprint coverage is deposited with for a policy of sensor `kind` ("sector" or
    "disc"); base: the scenario's sector, if already built."""
    fp = base if base is not None else sector(scn)
    if kind == "disc":
        return disc(scn, fp)
    if kind != "sector":
        raise ValueError(f"unknown sensor kind {kind!r}; allowed: 'sector', 'disc'")
    return fp


__all__ = ["coverage_sensor", "disc", "sector"]
