"""The compiled `control.agent_control` (`kernels.control.agent_control_fast`) is the NumPy
code it replaced, bit for bit.

The reference is the former `agent_control`, kept below verbatim (it calls the unchanged
`evaluate_neighbours` / `pair_avoidance`, `switching_mode`, `avoidance_linear` and
`avoidance_angular`). The two meet on thousands of random neighbourhoods of 1 to 40 agents and
obstacles, with the bands' edges hit exactly (d = r, d = R, |phi| = beta, |phi| = alpha), the
rear sector, neighbours inside r or on top of the agent, both coverage laws, both sign
functions, 'printed' and 'saturate', with and without the proximity ring and per-neighbour
detection radii; u, omega and the mode must be the same numbers (the same bits, zeros with
their signs, NaN where NaN). The claims the kernel rests on (NumPy's sums, products and
bearings; numba's hypot, cos, sin and floor-mod rounding as NumPy's) are checked on a million
values each, and whole runs are the same both ways.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numba as nb
import numpy as np
import pytest

from anisocov import load_scenario
from anisocov.kernels import control as kern
from anisocov.kernels.control import _np_sum, _wrap, agent_control_fast
from anisocov.model import control
from anisocov.model.avoidance import AvoidanceParams, facing_bearing
from anisocov.model.control import (
    AVOID_FULL,
    AVOID_LINEAR,
    COVERAGE,
    ControlGains,
    Neighbours,
    avoidance_angular,
    avoidance_linear,
    evaluate_neighbours,
    switching_mode,
)
from anisocov.model.geometry import FloatArray, wrap_angle
from anisocov.sim.simulation import Simulation


def _agent_control_reference(
    pose: FloatArray,
    cov: tuple[float, float],
    neigh: Neighbours,
    params: AvoidanceParams,
    gains: ControlGains,
) -> tuple[float, float, int]:
    """(u_i, omega_i, mode) of agent i by the switching law of Theorem 2.

    pose: (3,) own state; cov: (u_cov, omega_cov) from (19); neigh: the neighbours in S_i.
    """
    u_cov, w_cov = cov
    if len(neigh) == 0:
        return u_cov, w_cov, COVERAGE
    pair = evaluate_neighbours(pose, neigh, params)
    if neigh.omni is not None and np.any(neigh.omni):
        pair = replace(pair, sigma=np.where(neigh.omni, 0.0, pair.sigma))
    mode = switching_mode(pair)
    if mode == COVERAGE:
        return u_cov, w_cov, mode
    u_av = avoidance_linear(
        pair,
        float(pose[2]),
        gains.k_av,
        params.inside_safety == "saturate",
        gains.sign_width if gains.sign == "smooth" else None,
    )
    if mode == AVOID_LINEAR:
        return u_av, w_cov, mode
    return u_av, avoidance_angular(pair, u_av, float(pose[2]), neigh, gains.omega_max), mode


def _same(a: tuple[float, float, int], b: tuple[float, float, int]) -> bool:
    """The same (u, omega, mode): equal bits for the floats (NaN equal to NaN)."""
    if a[2] != b[2] or type(a[2]) is not type(b[2]):
        return False
    for x, y in zip(a[:2], b[:2], strict=True):
        if np.float64(x).tobytes() != np.float64(y).tobytes() and not (
            math.isnan(x) and math.isnan(y)
        ):
            return False
    return True


# ------------------------------------------------------------------------ random neighbourhoods


def _pick(rng: np.random.Generator, choices: list[FloatArray], p: list[float]) -> FloatArray:
    """Per element, one of the candidate arrays (K,), drawn with probabilities p."""
    which = rng.choice(len(choices), size=choices[0].shape[0], p=p)
    return np.choose(which, choices)


def _case(
    rng: np.random.Generator,
) -> tuple[FloatArray, tuple[float, float], Neighbours, AvoidanceParams, ControlGains]:
    """A random agent, its neighbourhood and parameters, with some values on the edges."""
    k = int(rng.choice([1, 1, 1, 2, 2, 3, 4, 5, 7, 8, 9, 15, 16, 17, 31, 40]))
    alpha = float(rng.uniform(0.2, 1.5))
    beta = alpha * float(rng.uniform(0.05, 0.95))
    big_r = float(rng.uniform(0.5, 6.0))
    small_r = big_r * float(rng.uniform(0.05, 0.9))
    theta = float(rng.uniform(-math.pi, math.pi))
    pose = np.array([rng.uniform(-20, 20), rng.uniform(-20, 20), theta])
    obstacle = rng.random(k) < 0.3
    rho = np.where(obstacle, rng.uniform(0.05, 2.0, k), 0.0)
    safety = np.where(obstacle, rng.uniform(0.05 * small_r, small_r, k), small_r)
    det = np.where(obstacle, safety + rng.uniform(0.1, big_r, k), big_r)
    # surface distances around the bands, bearings around the sectors' edges
    sign = rng.choice([-1.0, 1.0], size=k)
    dist = _pick(
        rng,
        [
            rng.uniform(0.0, 1.3 * big_r, k),
            small_r * (1 + rng.uniform(-1e-9, 1e-9, k)),
            big_r * (1 + rng.uniform(-1e-9, 1e-9, k)),
            rng.uniform(0.0, small_r, k),
            rng.uniform(small_r, big_r, k),
        ],
        [0.3, 0.1, 0.1, 0.1, 0.4],
    )
    bear = _pick(
        rng,
        [
            rng.uniform(-math.pi, math.pi, k),
            sign * rng.uniform(beta, alpha, k),
            sign * beta * (1 + rng.uniform(-1e-9, 1e-9, k)),
            sign * math.sqrt(alpha * beta) * (1 + rng.uniform(-1e-9, 1e-9, k)),
            sign * math.pi / 2 * (1 + rng.uniform(-1e-12, 1e-12, k)),
            math.pi + sign * rng.uniform(beta, alpha, k),  # the rear sector
            rng.uniform(-beta, beta, k),
        ],
        [0.2, 0.35, 0.1, 0.1, 0.05, 0.1, 0.1],
    )
    ang = theta + bear
    centre = (dist + rho)[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    positions = pose[:2] + centre
    if rng.random() < 0.05:
        positions[0] = pose[:2]  # on top of the agent
    # the edges exactly: d = r, d = R of neighbour 0, |phi| = beta or alpha of neighbour 0
    d0 = math.hypot(*(pose[:2] - positions[0])) - rho[0]
    edge = rng.integers(0, 6)
    if edge == 1 and d0 > 0:
        safety[0] = d0
    elif edge == 2 and d0 > safety[0]:
        det[0] = d0
    phi0 = float(abs(facing_bearing(-(pose[:2] - positions[:1]), np.full(1, theta))[0][0]))
    if edge == 3 and 0 < phi0 < alpha:
        beta = phi0
    elif edge == 4 and beta < phi0 < math.pi / 2:
        alpha = phi0
    params = AvoidanceParams(
        big_r, small_r, alpha, beta, "saturate" if rng.random() < 0.3 else "printed"
    )
    speeds = np.where(obstacle | (rng.random(k) < 0.1), 0.0, rng.uniform(-1.0, 2.0, k))
    heads = np.where(obstacle, 0.0, rng.uniform(-math.pi, math.pi, k))
    omni = rng.random(k) < 0.2 if rng.random() < 0.3 else None
    neigh = Neighbours(
        positions, heads, speeds, rho, safety, omni, det if rng.random() < 0.7 else None
    )
    gains = ControlGains(
        k_u=float(rng.uniform(0.1, 2)),
        k_omega=float(rng.uniform(0.1, 2)),
        k_av=float(rng.uniform(0.1, 50)),
        omega_max=float(rng.choice([1e-6, 0.5, 2.0, 1e6])),
        law="printed" if rng.random() < 0.5 else "ascent",
        sign="smooth" if rng.random() < 0.3 else "sgn",
        sign_width=float(rng.uniform(0.01, 1.0)),
    )
    cov = (float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)))
    return pose, cov, neigh, params, gains


@pytest.mark.parametrize("seed", range(4))
def test_the_fast_path_is_the_reference_bit_for_bit(seed: int) -> None:
    rng = np.random.default_rng(seed)
    modes = np.zeros(3, dtype=int)
    for _ in range(1500):
        case = _case(rng)
        ref = _agent_control_reference(*case)
        fast = control.agent_control_compiled(*case)
        assert fast is not None  # plain finite arrays: never the fallback
        assert _same(fast, ref), (case, fast, ref)
        assert _same(control.agent_control(*case), ref)
        modes[ref[2]] += 1
    assert (modes > 50).all(), modes  # every mode is exercised


def test_the_fast_path_on_paper_neighbourhoods() -> None:
    """The neighbourhoods of the paper's geometry (one agent ahead in the band, abeam, behind,
    inside r, obstacles), with the defaults of a scenario."""
    params = AvoidanceParams(1.5, 0.5, math.radians(40), math.radians(20))
    gains = ControlGains(0.5, 1.0, 40.0, 2.0)
    rng = np.random.default_rng(7)
    for _ in range(2000):
        pose = np.array([*rng.uniform(0, 15, 2), rng.uniform(-math.pi, math.pi)])
        k = int(rng.integers(1, 4))
        off = rng.uniform(-2, 2, (k, 2))
        neigh = Neighbours(
            pose[:2] + off,
            rng.uniform(-math.pi, math.pi, k),
            rng.uniform(0, 1, k),
            np.zeros(k),
            np.full(k, 0.5),
            None,
            np.full(k, 1.5),
        )
        ref = _agent_control_reference(pose, (0.2, -0.1), neigh, params, gains)
        assert _same(control.agent_control(pose, (0.2, -0.1), neigh, params, gains), ref)


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")  # the reference's, on NaN
@pytest.mark.parametrize(
    "change",
    [
        lambda n: replace(n, positions=n.positions.astype(np.float32)),
        lambda n: replace(n, positions=np.where(True, np.nan, n.positions)),
        lambda n: replace(n, speeds=np.full(len(n), np.inf)),
        lambda n: replace(n, omni=np.ones(len(n), dtype=int)),
        lambda n: replace(n, radius=n.radius[:1]),
        lambda n: replace(n, headings=list(n.headings)),
    ],
)
def test_what_it_does_not_cover_goes_to_the_reference(change) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(3)
    for _ in range(20):
        pose, cov, neigh, params, gains = _case(rng)
        if len(neigh) < 2:
            continue
        odd = change(neigh)
        assert control.agent_control_compiled(pose, cov, odd, params, gains) is None
        try:
            ref = _agent_control_reference(pose, cov, odd, params, gains)
        except Exception as err:  # the reference refuses it: so does agent_control
            with pytest.raises(type(err)):
                control.agent_control(pose, cov, odd, params, gains)
            continue
        assert _same(control.agent_control(pose, cov, odd, params, gains), ref)


def test_the_mode_codes_are_controls() -> None:
    assert (kern.COVERAGE, kern.AVOID_FULL, kern.AVOID_LINEAR) == (
        COVERAGE,
        AVOID_FULL,
        AVOID_LINEAR,
    )


def test_no_neighbour_is_coverage() -> None:
    params = AvoidanceParams(1.5, 0.5, 0.7, 0.35)
    gains = ControlGains(0.5, 1.0, 40.0, 2.0)
    pose = np.array([1.0, 2.0, 0.3])
    out = control.agent_control(pose, (0.25, -0.5), Neighbours.none(), params, gains)
    assert out == (0.25, -0.5, COVERAGE)
    assert (
        control.agent_control_compiled(pose, (0.25, -0.5), Neighbours.none(), params, gains) == out
    )


# ------------------------------------------------------------------- the claims, on 1e6 values


@nb.njit(cache=False)
def _numba_elementwise(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    out = np.empty((4, x.shape[0]))
    for i in range(x.shape[0]):
        out[0, i] = math.hypot(x[i], y[i])
        out[1, i] = math.cos(x[i])
        out[2, i] = math.sin(x[i])
        out[3, i] = _wrap(x[i])
    return out


def test_numba_rounds_hypot_cos_sin_and_the_wrap_as_numpy() -> None:
    rng = np.random.default_rng(11)
    n = 1_000_000
    x = rng.standard_normal(n) * 10.0 ** rng.uniform(-6, 3, n)
    x[:1000] = np.pi * rng.integers(-20, 20, 1000)  # multiples of pi
    y = rng.standard_normal(n) * 10.0 ** rng.uniform(-6, 3, n)
    got = _numba_elementwise(x, y)
    assert np.array_equal(got[0], np.hypot(x, y))
    assert np.array_equal(got[1], np.cos(x))
    assert np.array_equal(got[2], np.sin(x))
    assert np.array_equal(got[3], wrap_angle(x))
    assert np.exp(np.zeros(3))[0] == 1.0  # the one-term shortcut of avoidance_linear


def test_numpy_rounds_each_element_alike_whatever_the_array() -> None:
    """np.exp, x ** 3 and np.arctan2 give an element the same bits in a long array, in a row
    of a (2, K) block, alone, or strided (the kernel calls them on other arrays than the
    reference does); a product `@` does not depend on where its rows lie in memory (but on
    the number of rows: the kernel keeps the reference's shapes)."""
    rng = np.random.default_rng(13)
    n = 1_000_000
    x = np.clip(rng.standard_normal(n) * 10.0 ** rng.uniform(-3, 2.5, n), -740.0, 700.0)
    y = rng.standard_normal(n) * 10.0 ** rng.uniform(-3, 2.5, n)
    for f in (np.exp, lambda a: a**3):
        whole = f(x)
        assert np.array_equal(f(x.reshape(2, -1)).ravel(), whole)
        assert np.array_equal(f(np.stack([x, y])[0]), whole)
        assert all(f(x[i : i + 1])[0] == whole[i] or np.isnan(whole[i]) for i in range(3000))
    xy = np.stack([x, y], axis=1)
    assert np.array_equal(np.arctan2(xy[:, 1], xy[:, 0]), np.arctan2(y.copy(), x.copy()))
    assert all(np.arctan2(xy[i : i + 1, 1], xy[i : i + 1, 0])[0] == np.arctan2(y[i], x[i])
               for i in range(3000))  # fmt: skip
    buf = np.empty(200)
    for k in (1, 2, 3, 5, 8, 17, 40):
        a = rng.standard_normal((k, 2))
        h = rng.standard_normal(2)
        for start in range(8):
            view = buf[start : start + 2 * k].reshape(k, 2)
            view[...] = a
            assert np.array_equal(view @ h, a @ h)


@nb.njit(cache=False)
def _row_sums(a: np.ndarray) -> np.ndarray:
    out = np.empty(a.shape[0])
    for k in range(a.shape[0]):
        out[k] = (0.0 + a[k, 0]) + a[k, 1]
    return out


def test_the_sums_and_the_product_are_numpys() -> None:
    rng = np.random.default_rng(12)
    for n in [*range(0, 300), 1000, 4097]:
        for _ in range(8 if n < 300 else 2):
            a = rng.standard_normal(n) * 10.0 ** rng.uniform(-8, 8, n)
            if rng.random() < 0.2:
                a[rng.random(n) < 0.5] = -0.0
            assert np.float64(_np_sum(a)).tobytes() == np.float64(np.sum(a)).tobytes(), n
            s = rng.uniform(0, 1, n) ** rng.uniform(1, 30)
            p = 1.0
            for t in s:
                p = p * t
            assert p == np.prod(s)
    pairs = rng.standard_normal((1_000_000, 2)) * 10.0 ** rng.uniform(-8, 8, (1_000_000, 1))
    pairs[rng.random((1_000_000, 2)) < 0.05] = -0.0
    pairs[rng.random((1_000_000, 2)) < 0.05] = 0.0
    assert np.array_equal(
        np.signbit(_row_sums(pairs)), np.signbit(np.sum(pairs, axis=1))
    ) and np.array_equal(_row_sums(pairs), np.sum(pairs, axis=1))


# -------------------------------------------------------------------------------- whole runs


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("crowded", ["simulation.duration=15"]),
        (
            "crowded",
            [
                "simulation.duration=15",
                "safety.ring_radius=6.0",  # r = 3 m here: the ring flags neighbours omni
                "avoidance.sign=smooth",
            ],
        ),
        (
            "obstacles",
            [
                "simulation.duration=20",
                "coverage.law=printed",
                "avoidance.inside_safety=printed",
                "occlusion.enabled=false",
            ],
        ),
        (
            "paper",
            ["agents.count=100", "domain.width=100", "domain.height=100", "simulation.duration=6"],
        ),
    ],
)
def test_a_run_is_the_same_with_the_reference(name, overrides, same_run, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    taken = []

    def counted(*args):  # type: ignore[no-untyped-def]
        out = agent_control_fast(*args)
        taken.append(out is not None)
        return out

    monkeypatch.setattr(control, "_fast_control", lambda: counted)
    fast = Simulation(load_scenario(name, overrides), 0).run()
    assert len(taken) > 50 and all(taken)  # the compiled path, every time
    calls = []

    def reference(*args):  # type: ignore[no-untyped-def]
        calls.append(1)
        return _agent_control_reference(*args)

    monkeypatch.setattr(control, "agent_control", reference)
    monkeypatch.setattr("anisocov.policies.paper.agent_control", reference)
    ref = Simulation(load_scenario(name, overrides), 0).run()
    assert len(calls) > 50  # the runs avoid
    same_run(fast, ref)
