"""A lower bound on the time any strategy needs to cover a fraction f of D (issue 12, item 3).

Pure math on the grid and the sensor: no loop state, nothing of `simulation` is imported. The
derivation, its proof and the numbers for the built-in scenarios are in docs/bound.md; in short:

The simulator counts a cell covered when its level Q = sum_i Q_i (Eq. (4)) reaches C*, and its
covered fraction is (#cells of D with Q >= C*) / n_cells. Q is accumulated by the trapezoid
Q(t_k+1) = Q(t_k) + dt/2 (S(q_k) + S(q_k+1)) on cell centres, so by t_k = k dt the deposit
sum_c Q_c a_cell of one agent is at most k dt rate, where

    rate >= sup over poses of  M(pose) = sum_{cells c of the footprint sample} S(pose, c) a_cell

(`deposit_rate`). A fraction f covered means m = ceil(f n_cells) cells with Q >= C*, hence a
deposit of at least m C* a_cell (a deposit above C* on a cell is wasted, which only helps), and

    T(f) >= T_mass(f) = ceil(f n_cells) C* a_cell / (N rate).                            (B1)

Tighter for small f: the deposit that one pose puts on any fixed set of m cells is at most
top_m(pose), the sum of the m largest S a_cell of its sample, so with P(m) >= sup top_m

    T(f) >= ceil(f n_cells) C* a_cell / (N min(rate, P(m))).                                (B2)

P(1) = max cell value: (B2) contains the first-instant bound T >= C* / (N sup S); for m beyond
the footprint's cell count P(m) = rate and (B2) is (B1). `CoverageBound.t_lb` is (B2).

Priorities and heterogeneous teams (issue 13, `team_bound`): with per-cell targets C*(p) a cell c
is covered when Q_c >= C*_c, so m covered cells hold at least the sum of the m smallest C*_c
(the cheapest cells first); agent i with its own footprint deposits at most min(rate_i, P_i(m))
per second on any m cells, so

    T(f) >= (sum of the ceil(f n) smallest C*_c) a_cell / sum_i min(rate_i, P_i(m)).        (B3)

For a constant C* and N identical agents (B3) is (B2).

The proof that the sampled rate bounds every pose of the paper's sector is in
`bound_certificate`; `bound_table` gives what `anisocov bound SCENARIO` prints.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Hashable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import integrate
from scipy.stats import qmc

from ..model.coverage import Grid, sample_footprint
from ..model.geometry import FloatArray
from ..model.sensing import Footprint
from .bound_dual import DEFAULT_MAX_BOXES, cached_dual_weights

DEFAULT_POSES = 4096
"""Poses sampled by `deposit_rate` (a scrambled Halton set over sub-cell offset and heading)."""

DEFAULT_MARGIN = 0.01
"""Relative margin added to the sampled sup of the discrete footprint mass. On the paper's
sector the sampled masses spread by 0.1 % around their mean and a local search from the best
samples gains < 0.01 % over 4096 poses (docs/bound.md), so 1 % is ten times the spread; for
that sector on its 0.1 m grid `bound_certificate.certify_sector_rate` proves the resulting
rate >= the sup."""

# m = ceil(f n - _CEIL_SLACK): a fraction f = k / n computed in floating point is k (1 +- 2^-52);
# the slack keeps ceil from rounding k up to k + 1 (which would claim one cell too many) for
# any n < 10^9; rounding down instead only weakens the bound.
_CEIL_SLACK = 1e-6


def _sector_radial_integral(phi: float, fp: Footprint) -> float:
    """int_0^R S(d, phi) d dd for Eq. (3) at body bearing phi, |phi| < alpha, in closed form.

    With u = c1 = R^2 - d^2 and g = c2 c3 = alpha^2 - phi^2 (c2 + c3 = 2 alpha), S = u g /
    (g + 2 alpha u) and d dd = -du / 2, so the integral is
    (1/2) (g / 2 alpha) [R^2 - (g / 2 alpha) ln(1 + 2 alpha R^2 / g)].
    """
    a, r2 = fp.half_angle, fp.radius**2
    g = a * a - phi * phi
    if g <= 0.0:
        return 0.0
    b = g / (2.0 * a)
    return 0.5 * b * (r2 - b * math.log1p(r2 / b))


def footprint_mass(sensor: Any) -> float:
    """int S(q, p) dp [m^2/s]: the coverage one agent deposits per second in the continuum.

    For the sector `sensing.Footprint` (Eq. (3)) the radial integral is closed-form
    (`_sector_radial_integral`) and the bearing integral over (-alpha, alpha) is adaptive
    quadrature (error < 1e-12 relative). Any other sensor must expose its own integral as a
    numeric `mass` attribute (e.g. `sensing_disc.DiscFootprint.mass`).
    """
    if isinstance(sensor, Footprint):
        val, _ = integrate.quad(
            _sector_radial_integral,
            -sensor.half_angle,
            sensor.half_angle,
            args=(sensor,),
            epsabs=0.0,
            epsrel=1e-13,
            limit=200,
        )
        return float(val)
    mass = getattr(sensor, "mass", None)
    if callable(mass):
        mass = mass()
    if isinstance(mass, (int, float)) and math.isfinite(mass) and mass > 0:
        return float(mass)
    raise TypeError(
        f"footprint_mass needs a sensing.Footprint or a sensor with a finite positive `mass`, "
        f"got {type(sensor).__name__}"
    )


@dataclass(frozen=True)
class SampledMasses:
    """The sampled sup of the discrete footprint mass and of its top-m partial sums.

    mass_max, mass_mean, mass_min, mass_std: statistics of M(pose) over the poses [m^2/s];
    profile: (K,) max over the poses of the sum of the m = 1..K largest S a_cell of a sample
    (K = the most cells any sample held; beyond K the partial sum is the whole mass).
    """

    mass_max: float
    mass_mean: float
    mass_min: float
    mass_std: float
    profile: NDArray[np.float64] = field(repr=False)


def _open_grid(cell: float, reach: float) -> tuple[Grid, float]:
    """A grid without obstacles, with cell side `cell`, whose centre cell has at least `reach`
    of room on every side; returns it and the centre coordinate."""
    half = math.ceil(reach / cell) + 3
    g = Grid.rectangle(2 * half * cell, 2 * half * cell, cell)
    return g, half * cell


def _sample(cell: float, sensor: Any, n_poses: int, seed: int) -> SampledMasses:
    """Discrete footprint masses at `n_poses` poses covering sub-cell offset x heading.

    The mass of a sample depends only on the pose's offset from the cell lattice, in [0, h)^2,
    and on its heading; a quarter turn about a cell centre maps cell centres to cell centres,
    so headings in [0, pi/2) cover every pose. The grid is an open one: cells of D removed by
    walls or obstacles only lower a real sample, so the open sup bounds every pose in D.
    """
    reach = float(getattr(sensor, "radius", 1.0))
    pts = qmc.Halton(d=3, scramble=True, seed=seed).random(n_poses)
    while True:
        g, c = _open_grid(cell, reach)
        poses = np.column_stack([c + cell * pts[:, :2], 0.5 * math.pi * pts[:, 2]])
        masses = np.empty(n_poses)
        prof = np.zeros(0)
        clipped = False
        for k, pose in enumerate(poses):
            smp = sample_footprint(g, pose, sensor)
            if smp.rows.size and (
                min(smp.rows.min(), smp.cols.min()) == 0
                or smp.rows.max() == g.ny - 1
                or smp.cols.max() == g.nx - 1
            ):
                clipped = True  # the sensor reaches further than its `radius`: grow the grid
                break
            top = np.cumsum(np.sort(np.asarray(smp.s, dtype=float))[::-1] * (cell * cell))
            masses[k] = float(top[-1]) if top.size else 0.0
            if top.size > prof.size:  # a partial sum beyond a sample's cells is its whole mass
                prof = np.concatenate(
                    [prof, np.full(top.size - prof.size, prof[-1] if prof.size else 0.0)]
                )
            elif top.size < prof.size:
                top = np.concatenate([top, np.full(prof.size - top.size, masses[k])])
            np.maximum(prof, top, out=prof)
        if not clipped:
            break
        reach *= 2.0
    return SampledMasses(
        float(masses.max()), float(masses.mean()), float(masses.min()), float(masses.std()), prof
    )


@functools.lru_cache(maxsize=32)
def _sample_cached(cell: float, sensor: Hashable, n_poses: int, seed: int) -> SampledMasses:
    return _sample(cell, sensor, n_poses, seed)


def sampled_masses(grid: Grid, sensor: Any, n_poses: int, seed: int) -> SampledMasses:
    """The footprint masses of `n_poses` seeded poses on `grid`'s cell size (`_sample`),
    cached per (cell, sensor, n_poses, seed) when the sensor is hashable."""
    if not (isinstance(n_poses, int) and n_poses >= 16):
        raise ValueError(f"n_poses must be an integer >= 16, got {n_poses!r}")
    try:
        hash(sensor)
    except TypeError:
        return _sample(grid.cell, sensor, n_poses, seed)
    return _sample_cached(grid.cell, sensor, n_poses, seed)


def _margined(s: SampledMasses, margin: float) -> float:
    """max + max(margin max, max - mean): at least the relative margin, and at least the
    sampled excursion above the mean once more (a sensor with a rougher lattice sum than the
    sector's gets a wider margin)."""
    if not (math.isfinite(margin) and 0.0 <= margin < 1.0):
        raise ValueError(f"margin must be in [0, 1), got {margin}")
    return s.mass_max + max(margin * s.mass_max, s.mass_max - s.mass_mean)


def deposit_rate(
    grid: Grid,
    sensor: Any,
    n_poses: int = DEFAULT_POSES,
    *,
    seed: int = 0,
    margin: float = DEFAULT_MARGIN,
) -> float:
    """Upper bound on the coverage one agent deposits per second on D [m^2/s].

    The sup over poses of M(pose) = sum_c S(pose, c) a_cell over the cells that
    `coverage.sample_footprint(grid, pose, sensor)` returns (the simulator's deposit: cell
    centres, the apex disc left out), estimated at `n_poses` poses (a seeded Halton
    set over the sub-cell offset in [0, h)^2 and the heading in [0, pi/2), on an open grid
    with `grid.cell`) and raised by `_margined`: max + max(margin max, max - mean). Works for
    any sensor `sample_footprint` accepts; its `radius` attribute, when present, sizes the
    sampling grid (which grows until no sample touches its edge).
    Per step of the trapezoid the loop deposits dt/2 (M(q_k) + M(q_k+1)) <= dt rate.
    Cached per (cell, sensor, n_poses, seed) when the sensor is hashable.
    """
    return _margined(sampled_masses(grid, sensor, n_poses, seed), margin)


def deposit_profile(
    grid: Grid,
    sensor: Any,
    n_poses: int = DEFAULT_POSES,
    *,
    seed: int = 0,
    margin: float = DEFAULT_MARGIN,
) -> FloatArray:
    """(K,) upper bounds P(m), m = 1..K, on what one agent deposits per second on any m cells.

    P(m) = min(rate, (1 + margin) max over the sampled poses of the sum of the m largest
    S a_cell of the sample, m sup S a_cell); for m > K (more cells than any footprint sample
    holds) P(m) = rate (`deposit_rate`). The term m sup S a_cell is exact (no cell value
    exceeds sup S) when the sensor states its `max_sensing` (`sensing.Footprint.max_sensing`);
    P(1) is then the rigorous first-instant rate. Nondecreasing in m.
    """
    s = sampled_masses(grid, sensor, n_poses, seed)
    rate = _margined(s, margin)
    prof = np.minimum(s.profile * (1.0 + margin), rate)
    peak = getattr(sensor, "max_sensing", None)
    if isinstance(peak, (int, float)) and math.isfinite(peak) and peak > 0:
        m = np.arange(1, prof.size + 1)
        prof = np.minimum(prof, m * (float(peak) * grid.cell_area))
    return np.maximum.accumulate(prof)


@dataclass(frozen=True)
class CoverageBound:
    """The coverage-time lower bound of one set-up (docs/bound.md).

    c_star: C*; area: |D| as the simulator counts it, n_cells x cell area [m^2]; n_agents: N;
    rate: per-agent deposit-rate bound [m^2/s] (`deposit_rate`); n_cells: cells of D;
    profile: optional (K,) P(m) of `deposit_profile` as a tuple, the tighter bound (B2) for
    fractions below K / n_cells (empty: (B1) alone).

    Priorities and mixed teams (B3, `team_bound`): targets: the n_cells targets C*(p) of the
    cells of D in ascending order (empty: every cell needs c_star; with targets, c_star is their
    max); agent_rates: rate_i of each agent (empty: n_agents identical agents of `rate`; given:
    n_agents = its length and `rate` their max); agent_profiles: P_i(m) of each agent (empty:
    none, or `profile` for every agent when agent_rates is empty).
    """

    c_star: float
    area: float
    n_agents: int
    rate: float
    n_cells: int
    profile: tuple[float, ...] = field(default=(), repr=False)
    targets: tuple[float, ...] = field(default=(), repr=False)
    agent_rates: tuple[float, ...] = field(default=(), repr=False)
    agent_profiles: tuple[tuple[float, ...], ...] = field(default=(), repr=False)
    dual_doses: tuple[float, ...] = field(default=(), repr=False)

    def __post_init__(self) -> None:
        for name in ("c_star", "area", "rate"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        for name in ("n_agents", "n_cells"):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and v >= 1):
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        if any(not (math.isfinite(p) and p > 0) for p in self.profile):
            raise ValueError("profile values must be finite numbers > 0")
        if self.targets:
            t = np.asarray(self.targets, dtype=float)
            if t.size != self.n_cells or not np.all(np.isfinite(t)) or t[0] < 0:
                raise ValueError("targets must be n_cells finite values >= 0")
            if np.any(np.diff(t) < 0):
                raise ValueError("targets must be in ascending order")
        if self.agent_rates:
            if len(self.agent_rates) != self.n_agents:
                raise ValueError("agent_rates must have n_agents entries")
            if any(not (math.isfinite(r) and r > 0) for r in self.agent_rates):
                raise ValueError("agent_rates must be finite numbers > 0")
            if self.agent_profiles and len(self.agent_profiles) != self.n_agents:
                raise ValueError("agent_profiles must have n_agents entries (or none)")
        elif self.agent_profiles:
            raise ValueError("agent_profiles need agent_rates")
        if self.dual_doses:
            d = np.asarray(self.dual_doses, dtype=float)
            if d.size != self.n_cells or not np.all(np.isfinite(d)) or d[0] < 0:
                raise ValueError("dual_doses must be n_cells finite values >= 0")
            if np.any(np.diff(d) < 0):
                raise ValueError("dual_doses must be in ascending order")

    @functools.cached_property
    def _target_sums(self) -> FloatArray:
        """(n_cells + 1,) S_m = sum of the m smallest targets, S_0 = 0."""
        return np.concatenate([[0.0], np.cumsum(np.asarray(self.targets, dtype=float))])

    def dose_needed(self, m: NDArray[np.int64]) -> FloatArray:
        """The dose [m^2 level] that m covered cells hold at least: m C* a_cell, or with
        targets (sum of the m smallest C*(p)) a_cell (B3)."""
        if not self.targets:
            return np.asarray(m * (self.c_star * self.cell_area), dtype=np.float64)
        return np.asarray(self._target_sums[m] * self.cell_area, dtype=np.float64)

    def team_rate(self, m: NDArray[np.int64]) -> FloatArray:
        """sum_i min(rate_i, P_i(m)): the most the team deposits per second on any m cells."""
        if not self.agent_rates:
            per = np.full(m.shape, self.rate)
            if self.profile:
                prof = np.asarray(self.profile)
                small = (m >= 1) & (m <= prof.size)
                per[small] = np.minimum(self.rate, prof[m[small] - 1])
            return self.n_agents * per
        total = np.zeros(m.shape)
        for i, rate_i in enumerate(self.agent_rates):
            per = np.full(m.shape, rate_i)
            if self.agent_profiles and self.agent_profiles[i]:
                prof = np.asarray(self.agent_profiles[i])
                small = (m >= 1) & (m <= prof.size)
                per[small] = np.minimum(rate_i, prof[m[small] - 1])
            total += per
        return total

    @functools.cached_property
    def _dual_sums(self) -> FloatArray:
        """(n_cells + 1,) the sum of the m smallest dual doses, m = 0..n_cells."""
        return np.concatenate([[0.0], np.cumsum(np.asarray(self.dual_doses, dtype=float))])

    @property
    def has_dual(self) -> bool:
        """True when the weighted bound (B4) is available (`dual_doses`)."""
        return bool(self.dual_doses)

    def t_lb_weighted(self, f: ArrayLike) -> Any:
        """(B4) alone: (sum of the ceil(f n) smallest dual doses) / N [s]; NaN without weights."""
        m = self.cells_needed(f)
        out = self._dual_sums[m] / self.n_agents if self.dual_doses else np.full(m.shape, np.nan)
        return float(out) if np.ndim(out) == 0 else out

    def t_lb_dual(self, f: ArrayLike) -> Any:
        """max((B2)/(B3), (B4)) [s]: (B4) = (sum of the ceil(f n) smallest w_c C*_c a / rho) / N,
        the weighted bound of `bound_dual` (docs/bound.md), never below `t_lb`; NaN (of f's
        shape) when no weights were computed (`has_dual` False)."""
        m = self.cells_needed(f)
        if not self.dual_doses:
            nan = np.full(m.shape, np.nan)
            return float(nan) if np.ndim(nan) == 0 else nan
        out = np.maximum(self._dual_sums[m] / self.n_agents, np.asarray(self.t_lb(f)))
        return float(out) if np.ndim(out) == 0 else out

    def efficiency_dual(self, f: ArrayLike, t_f: Any) -> Any:
        """eta against the tighter bound: t_lb_dual(f) / T(f), as `efficiency` (NaN without
        weights)."""
        if t_f is None:
            return None
        tf = np.asarray(
            [np.nan if v is None else v for v in t_f] if isinstance(t_f, (list, tuple)) else t_f,
            dtype=float,
        )
        with np.errstate(divide="ignore", invalid="ignore"):
            out = np.asarray(self.t_lb_dual(f), dtype=float) / tf
        return float(out) if np.ndim(out) == 0 else out

    @property
    def cell_area(self) -> float:
        return self.area / self.n_cells

    def cells_needed(self, f: ArrayLike) -> NDArray[np.int64]:
        """ceil(f n_cells): cells with Q >= C* that a covered fraction f requires. f in [0, 1]."""
        fa = np.asarray(f, dtype=float)
        if not np.all((fa >= 0.0) & (fa <= 1.0)):  # also refuses NaN
            bad = fa[~((fa >= 0.0) & (fa <= 1.0))].ravel()[0]
            raise ValueError(f"covered fraction f must be in [0, 1], got {bad}")
        return np.maximum(0, np.ceil(fa * self.n_cells - _CEIL_SLACK)).astype(np.int64)

    def t_lb_mass(self, f: ArrayLike) -> Any:
        """(B1) ceil(f n_cells) C* a_cell / (N rate) [s]; same shape as f (float for a scalar)."""
        m = self.cells_needed(f)
        out: Any
        if self.targets or self.agent_rates:  # (B3) without the profiles
            rates = self.agent_rates or (self.rate,) * self.n_agents
            out = self.dose_needed(m) / float(sum(rates))
        else:
            out = m * (self.c_star * self.cell_area) / (self.n_agents * self.rate)
        return float(out) if np.ndim(out) == 0 else out

    def t_lb(self, f: ArrayLike) -> Any:
        """(B2) ceil(f n_cells) C* a_cell / (N min(rate, P(m))) [s], >= (B1); vectorised.

        No strategy on these agents, sensor and grid has a covered fraction >= f at any time
        t < t_lb(f). f in [0, 1]; float for a scalar f, else an array of f's shape. With
        targets or agent_rates it is (B3): dose_needed(m) / team_rate(m).
        """
        m = self.cells_needed(f)
        if self.targets or self.agent_rates:
            out = self.dose_needed(m) / self.team_rate(m)
            return float(out) if np.ndim(out) == 0 else out
        per = np.full(m.shape, self.rate)
        if self.profile:
            prof = np.asarray(self.profile)
            small = (m >= 1) & (m <= prof.size)
            per[small] = np.minimum(self.rate, prof[m[small] - 1])
        out = m * (self.c_star * self.cell_area) / (self.n_agents * per)
        return float(out) if np.ndim(out) == 0 else out

    def efficiency(self, f: ArrayLike, t_f: Any) -> Any:
        """eta(f) = t_lb(f) / T(f), T(f) the run's first time with covered fraction >= f.

        In (0, 1] for a valid run (> 1 would mean the bound was beaten). t_f None (the run
        never reached f) gives None; NaN gives NaN; arrays are elementwise, with None read as
        NaN; 0/0 (f = 0 at t = 0) is NaN.
        """
        if t_f is None:
            return None
        tf = np.asarray(
            [np.nan if v is None else v for v in t_f] if isinstance(t_f, (list, tuple)) else t_f,
            dtype=float,
        )
        lb = np.asarray(self.t_lb(f), dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            out = lb / tf
        return float(out) if np.ndim(out) == 0 else out


def team_bound(
    grid: Grid,
    c_star: float | ArrayLike,
    sensors: Sequence[Any] | None = None,
    *,
    rates: Sequence[float] | None = None,
    profiles: Sequence[Sequence[float]] | None = None,
    n_poses: int = DEFAULT_POSES,
    margin: float = DEFAULT_MARGIN,
) -> CoverageBound:
    """(B3): the bound for per-cell targets and a team of agents with their own footprints.

    c_star: C*, or the (ny, nx) map C*(p) (`priority.target_map`; only its cells of D count);
    sensors: one footprint per agent (the rate_i and P_i(m) of each are sampled by
    `deposit_rate` / `deposit_profile`, once per distinct footprint); or rates (and optionally
    profiles) given directly, one per agent. A constant C* gives no `targets` (B2's numerator).
    """
    n_cells = int(np.count_nonzero(grid.in_domain))
    targets: tuple[float, ...] = ()
    if np.ndim(c_star) == 0:
        c_max = float(c_star)  # type: ignore[arg-type]
    else:
        cmap = np.asarray(c_star, dtype=float).reshape(grid.ny, grid.nx)
        cells = np.sort(cmap[grid.in_domain])
        c_max, targets = float(cells[-1]), tuple(float(v) for v in cells)
    if rates is None:
        if not sensors:
            raise ValueError("give sensors (one footprint per agent) or rates")
        rates = [deposit_rate(grid, s, n_poses, margin=margin) for s in sensors]
        profiles = [
            tuple(float(p) for p in deposit_profile(grid, s, n_poses, margin=margin))
            for s in sensors
        ]
    agent_rates = tuple(float(r) for r in rates)
    agent_profiles = tuple(tuple(float(v) for v in p) for p in profiles) if profiles else ()
    return CoverageBound(
        c_star=c_max,
        area=n_cells * grid.cell_area,
        n_agents=len(agent_rates),
        rate=max(agent_rates) if agent_rates else 0.0,
        n_cells=n_cells,
        targets=targets,
        agent_rates=agent_rates,
        agent_profiles=agent_profiles,
    )


def bound_for(
    setup: Any,
    *,
    n_poses: int = DEFAULT_POSES,
    margin: float = DEFAULT_MARGIN,
    dual: bool = False,
    dual_boxes: int = DEFAULT_MAX_BOXES,
) -> CoverageBound:
    """The `CoverageBound` of a set-up (`build_setup(scenario)`): its grid, the sensor the loop
    deposits with (`setup.sensor` when present, else `setup.footprint`), N from the initial
    poses and C* from the scenario, or the targets C*(p) of its priority map
    (`setup.c_star_map`, (B3)); a mixed team (`setup.team`) sums its agents' own rates (B3).
    dual: also the weighted bound (B4, `bound_dual.cached_dual_weights`; tens of seconds the
    first time for a set of cells of D, cached in the process), for the sector of Eq. (3) and
    identical agents; `dual_doses` stays empty otherwise. dual_boxes: the proof's budget of pose
    boxes (a smaller one is faster and gives a looser, still valid, rho)."""
    grid: Grid = setup.grid
    sensor = getattr(setup, "sensor", None) or setup.footprint
    team = getattr(setup, "team", None)
    each = team.coverage_footprints(sensor) if team is not None else None
    if each is not None:  # a mixed team: per-agent rates and profiles (B3)
        return team_bound(grid, setup.c_star_field, list(each), n_poses=n_poses, margin=margin)
    n_cells = int(np.count_nonzero(grid.in_domain))
    prof = deposit_profile(grid, sensor, n_poses, margin=margin)
    cmap = getattr(setup, "c_star_map", None)
    targets: tuple[float, ...] = ()
    c_star = float(setup.scenario.coverage.c_star)
    if cmap is not None:
        cells = np.sort(np.asarray(cmap, dtype=float)[grid.in_domain])
        targets, c_star = tuple(float(v) for v in cells), float(cells[-1])
    doses: tuple[float, ...] = ()
    if dual and isinstance(sensor, Footprint):
        cs = np.asarray(cmap, dtype=float) if cmap is not None else c_star
        weights = cached_dual_weights(grid, sensor, c_star=cs, max_boxes=dual_boxes)
        doses = tuple(float(v) for v in weights.sorted_doses(grid, cs))
    return CoverageBound(
        c_star=c_star,
        area=n_cells * grid.cell_area,
        n_agents=int(np.asarray(setup.initial_poses).shape[0]),
        rate=deposit_rate(grid, sensor, n_poses, margin=margin),
        n_cells=n_cells,
        profile=tuple(float(p) for p in prof),
        targets=targets,
        dual_doses=doses,
    )


def bound_curve(bound: CoverageBound, fractions: ArrayLike) -> FloatArray:
    """t_lb at each fraction: (M,) seconds for (M,) fractions in [0, 1], for plotting."""
    return np.atleast_1d(np.asarray(bound.t_lb(np.asarray(fractions, dtype=float)), dtype=float))


def bound_table(
    setup: Any, title: str, *, dual: bool = False, dual_boxes: int = DEFAULT_MAX_BOXES
) -> list[str]:
    """The bound of a set-up and its ingredients as the lines of a Markdown table (what
    `anisocov bound SCENARIO` prints; docs/bound.md): N, the cells of D, int S dp, the
    sampled mean and max of the discrete mass, the rate, P(1), the footprint cells, and
    T_lb(f) with (B1) for f = 0.5, 0.9, 0.99, 1. dual: also the weighted bound (B4): its
    certified rho, the LP's lattice estimate and max(B2, B4) at the same fractions, with the
    proof's budget `dual_boxes`."""
    b = bound_for(setup, dual=dual, dual_boxes=dual_boxes)
    sensor = getattr(setup, "sensor", None) or setup.footprint
    s = sampled_masses(setup.grid, sensor, DEFAULT_POSES, 0)
    mass = footprint_mass(sensor)
    rows = [
        ("N agents", f"{b.n_agents}"),
        ("cells of D, |D|", f"{b.n_cells}, {b.area:.2f} m^2"),
        ("int S dp (continuum)", f"{mass:.6f} m^2/s"),
        ("sampled mean of the discrete mass", f"{s.mass_mean:.6f} m^2/s"),
        ("sampled max of the discrete mass", f"{s.mass_max:.6f} m^2/s"),
        ("rate (max + margin)", f"{b.rate:.6f} m^2/s ({b.rate / mass - 1:+.3%} vs int S)"),
        ("P(1) (largest cell value x a_cell)", f"{b.profile[0]:.6g} m^2/s"),
        ("footprint cells (most in one sample)", f"{len(b.profile)}"),
    ]
    for f in (0.5, 0.9, 0.99, 1.0):
        rows.append((f"T_lb({f:g})", f"{b.t_lb(f):.3f} s (B1: {b.t_lb_mass(f):.3f} s)"))
    if b.has_dual:
        cmap = getattr(setup, "c_star_map", None)
        cs = np.asarray(cmap, dtype=float) if cmap is not None else b.c_star
        w = cached_dual_weights(setup.grid, sensor, c_star=cs, max_boxes=dual_boxes)
        c = w.certificate
        rows.append(
            (
                "B4 weights: certified rho / best pose found",
                f"{c.rho:.4f} / {c.attained:.4f} ({c.boxes} pose boxes)",
            )
        )
        lp = w.lp_time / b.n_agents
        rows.append((f"LP lattice estimate T({w.fraction:g}) (not a bound)", f"{lp:.3f} s"))
        for f in (0.5, 0.9, 0.99, 1.0):
            raw = b.t_lb_weighted(f)
            rows.append((f"T_lb dual({f:g})", f"{b.t_lb_dual(f):.3f} s (B4: {raw:.3f} s)"))
    return [f"| {title} | value |", "|---|---|", *(f"| {k} | {v} |" for k, v in rows)]


__all__ = [
    "DEFAULT_MARGIN",
    "DEFAULT_POSES",
    "CoverageBound",
    "SampledMasses",
    "bound_curve",
    "bound_for",
    "bound_table",
    "deposit_profile",
    "deposit_rate",
    "footprint_mass",
    "sampled_masses",
    "team_bound",
]
