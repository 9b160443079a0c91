"""Compiling a cold run's kernels on two cores at once (issue 27).

numba compiles one function at a time in a process (its compiler lock), in the order the first
steps call them, so a run with an empty cache spends most of its first seconds compiling on
one core. `warm_kernels(sim)` forks two throwaway copies of the prepared `Simulation` (fork
shares its memory copy-on-write, so the set-up is not redone) and has them make the compiled
calls of one step between them:

- the first half (`first_half`): perception with agent 1 placed face to face with agent 0 at
  R/2 and the blind-closing test, then the footprint samples of all agents and of one, the
  integrals (18) with the opening deposit, the closing deposit (with shared Q made inside the
  next opening call, which is then compiled too), the global level Q and the error E (the
  engine), the deposits of a team at rest on covered ground (`kernels.deposit_covered`), then
  the moved agents of the integrator and the safety state of the start (the recorder:
  `kernels.safety.safety_state`, whose leaves the other half's guard has cached by then);
- the second half (`second_half`): the reach and the guarded move (1) at the nominal
  controls, then the policy's reaction with the two agents face to face (so that the
  avoidance law (22), (32) runs) and at the start.

On the paper's scenario the halves take about 8 s of one core each (of the ~16 s that one
process takes alone: benchmarks/first_run.py --halves; benchmarks/compile_profile.py lists the
compiles function by function): the second half reaches the reaction after the first has
cached perception's kernels (its first ~2 s), so it compiles only the law's. Since the guard
compiles without its obstacle and polygon code for a rectangle-only domain (issue 27), the
guard's half was the shorter one, so the reaction moved to it from the engine's. Before
forking, this process loads numba's typing and lowering registries (`load_registries`, ~0.15 s
that its first compiled call would pay anyway), so that the copies inherit them instead of each
loading them.

Each copy writes what it compiled into numba's on-disk cache (`cache=True`) and exits; the
run, which waits for both, then loads its kernels from there instead of compiling them. A
copy changes only its own memory, so the run is the same, bit for bit, as without the
warm-up; a copy that fails (any exception, a signal) leaves its kernels to the run, which
compiles them as it always did. Nothing here runs where it cannot pay (`worth_it`): one core,
no `os.fork`, another engine than numba's, or numba's thread pool already started in this
process (a forked copy could not use it).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from ..model.geometry import FloatArray
from ..policies.base import Observation, Percept
from .cores import usable_cores
from .perception import blind_closing, perceive

if TYPE_CHECKING:
    from .simulation import Simulation


def _pool_started() -> bool:
    """Has numba started its thread pool (a parallel kernel ran) in this process?"""
    parallel = sys.modules.get("numba.np.ufunc.parallel")
    return bool(getattr(parallel, "_is_initialized", False))


def worth_it(sim: Simulation) -> bool:
    """Would two forked copies compile `sim`'s kernels faster than the run alone? Only for
    a built-in policy (a user's code might not stand being run on a copy, or never return)."""
    module = type(sim.policy).__module__
    return (
        hasattr(os, "fork")
        and usable_cores() >= 2
        and getattr(sim.engine, "name", None) == "numba"
        and (module == "anisocov" or module.startswith("anisocov."))
        and not _pool_started()
    )


def _facing(sim: Simulation) -> FloatArray:
    """The (N, 3) poses of `sim` with agent 1 at R/2 in front of agent 0, looking back at it
    (so that each is in the other's sensing sector); the poses themselves for one agent."""
    poses = sim.poses.copy()
    if sim.n >= 2:
        th = float(poses[0, 2])
        ahead = 0.5 * sim.setup.footprint.radius * np.array([np.cos(th), np.sin(th)])
        poses[1, :2] = poses[0, :2] + ahead
        poses[1, 2] = np.arctan2(np.sin(th + np.pi), np.cos(th + np.pi))
    return poses


def _observation(sim: Simulation, poses: FloatArray) -> Observation:
    """What the policy observes at (N, 3) `poses`: zero integrals (18), all agents active."""
    n = sim.n
    ro = poses.view()
    ro.flags.writeable = False
    return Observation(0.0, sim.step_index, ro, np.zeros((n, 3)), np.ones(n, dtype=bool),
                       sim.memory, sim.applied.copy())  # fmt: skip


def _react(sim: Simulation, poses: FloatArray) -> None:
    """The policy's nominal controls and its reaction to what the agents perceive at (N, 3)
    `poses`, all moving at 1 m/s (so that closing pairs are tested); a reaction that raises
    (a policy that needs a real state) is let be."""
    speeds = np.ones(sim.n)  # as the loop's u: (N,) float64
    obs = _observation(sim, poses)
    nominal = sim.policy.nominal(obs)
    percept = Percept(poses, perceive(poses, speeds, sim.setup), speeds)
    with contextlib.suppress(Exception):
        sim.policy.react(obs, nominal, percept)


def first_half(sim: Simulation) -> None:
    """Perception of two agents face to face and the blind-closing test, the engine's
    compiled calls of a step, then the integrator's moved agents and the recorder's safety
    state of the start (see the module docstring); changes `sim` (call it on a copy)."""
    su, n = sim.setup, sim.n
    facing = _facing(sim)
    perceive(facing, np.ones(n), su)
    if n >= 2:  # agent 1 halfway closer to agent 0
        closer = facing.copy()
        closer[1, :2] = 0.5 * (facing[0, :2] + facing[1, :2])
        blind_closing(facing, closer, su.footprint, None if su.team.uniform_sensor else su.team)
    half = 0.5 * sim.dt
    sim.engine.sample(sim.poses)
    _, after_open = sim.engine.integrals_then_deposit(sim.poses[:, 2], half)
    sim.engine.commit(after_open)
    sim.engine.sample(sim.poses, [0])
    sim.engine.deposit(half)  # shared Q: a pending close, made by the next opening call
    _, after_open = sim.engine.integrals_then_deposit(sim.poses[:, 2], half)
    sim.engine.commit(after_open)
    sim.engine.deposit(half)
    _ = sim.q_total, sim.error, sim.n_covered
    sim.q_total[:] = np.inf  # every sample cell covered: a team at rest on covered ground
    for _ in range(2):  # the first call finds them covered, the second (with a close) skips
        _, after_open = sim.engine.integrals_then_deposit(sim.poses[:, 2], half)
        sim.engine.deposit(half)
    start = sim.poses.copy()  # the second half's guard has cached their leaves by now:
    sim.integrator.moved(start, facing)
    sim.recorder.start(start)


def second_half(sim: Simulation) -> None:
    """The reach and the guarded move (1) at the nominal controls, then the policy's reaction
    with two agents face to face and at the start (see the module docstring); changes `sim`
    (call it on a copy)."""
    n = sim.n
    start = sim.poses.copy()
    nominal = np.asarray(sim.policy.nominal(_observation(sim, start)), dtype=float)
    u, w = nominal[:, 0].copy(), nominal[:, 1].copy()  # (N,) float64 each, as the loop's
    sim.integrator.reach(start, u, w, sim.dt)
    sim.integrator.move(start, u, w, sim.dt, sim.recorder, np.zeros(n, dtype=bool))
    for poses in (_facing(sim), start):  # perception is cached by then (`first_half`)
        _react(sim, poses)


HALVES: tuple[Callable[[Simulation], None], ...] = (second_half, first_half)
"""What the forked copies do, one each (the one with the guard, the longest kernel, first)."""


WAIT_S = 300.0
"""The longest the run waits for the copies [s] (the cold compile takes ~8 s of one core
each); a copy still running then is killed and the run compiles what is left itself."""


def load_registries() -> bool:
    """Load numba's typing and lowering registries in this process now (what its first
    compiled call, a cache load included, does: ~0.15 s of importing and installing numba's
    implementations); True if they loaded (False: numba's internals moved, nothing done)."""
    try:
        from numba.core.registry import cpu_target

        cpu_target.target_context.refresh()
        cpu_target.typing_context.refresh()
    except Exception:  # an internal API: the first compiled call loads them as before
        return False
    return True


def _die_with(parent: int) -> None:
    """Have the kernel kill this process when its parent ends (Linux's PR_SET_PDEATHSIG), so
    that a run killed while it waits leaves no copy behind; elsewhere nothing."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # 1: PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent ended before the request
        os._exit(1)


def _child(work: Callable[[Simulation], None], sim: Simulation, parent: int) -> None:
    """The forked copy: `work(sim)`, then out at once (no exit handlers, no flushing of the
    parent's buffers); a signal ends it as by default, and so does the parent's end."""
    code = 1
    try:
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, signal.SIG_DFL)
        _die_with(parent)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)  # stdout is the parent's; numba's warnings still go to stderr
        work(sim)
        code = 0
    except BaseException:  # the run compiles what this copy did not
        code = 1
    finally:
        os._exit(code)


def _kill(pid: int) -> int:
    """SIGKILL the copy `pid` and reap it; its exit status."""
    with contextlib.suppress(OSError):
        os.kill(pid, signal.SIGKILL)
    try:
        return os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])
    except OSError:
        return -int(signal.SIGKILL)


def warm_kernels(sim: Simulation, wait: float = WAIT_S) -> list[int]:
    """Compile the kernels of `sim`'s steps in two forked copies at once and wait for both,
    at most `wait` seconds (see the module docstring); their exit statuses (0: that half
    compiled; negative: ended by that signal), [] where it does not pay (`worth_it`). `sim`
    itself is not changed. Ctrl-C or SIGTERM while waiting kills the copies and is raised."""
    if not worth_it(sim):
        return []
    for stream in (sys.stdout, sys.stderr):  # nothing buffered is written twice
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    load_registries()  # once here, inherited by both copies (and needed by the run anyway)
    parent = os.getpid()
    running: list[int] = []
    codes: list[int] = []
    try:
        for work in HALVES:
            pid = os.fork()
            if pid == 0:
                _child(work, sim, parent)  # never returns
            running.append(pid)
        deadline = time.monotonic() + wait
        while running and time.monotonic() < deadline:
            for pid in list(running):
                done, status = os.waitpid(pid, os.WNOHANG)
                if done:
                    running.remove(pid)
                    codes.append(os.waitstatus_to_exitcode(status))
            if running:
                time.sleep(0.02)
    finally:  # out of time, or an exception (Ctrl-C): no copy outlives the wait
        codes += [_kill(pid) for pid in running]
    return codes


__all__ = [
    "HALVES",
    "first_half",
    "load_registries",
    "second_half",
    "warm_kernels",
    "worth_it",
]
