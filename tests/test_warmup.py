"""The cold run's kernels compiled in two forked copies (`sim.warmup`, issue 27): the copies
change nothing of the run (the same numbers as a run without them), they compile what a step
needs (the run then compiles nothing), they do not outlive the wait, and nothing is forked
where it cannot pay."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from anisocov import load_scenario
from anisocov.sim import warmup
from anisocov.sim.cores import usable_cores
from anisocov.sim.simulation import Simulation

TINY = ["domain.cell=0.5", "simulation.duration=3"]
SRC = str(Path(__file__).resolve().parents[1] / "src")


def _sim(*more: str) -> Simulation:
    return Simulation(load_scenario("paper", [*TINY, *more]), 0)


LEAVE = textwrap.dedent(
    """
    import sys
    import numpy as np
    sys.path.insert(0, sys.argv[1])
    from conftest import _assert_same_run
    from anisocov import load_scenario
    from anisocov.sim import warmup
    from anisocov.sim.simulation import Simulation

    def sim():
        return Simulation(load_scenario("paper", ["domain.cell=0.5", "simulation.duration=3"]), 0)

    reference = sim().run()
    s = sim()
    before = s.poses.copy(), s.q_total.copy(), s.recorder.safety.min_pair_distance
    codes = warmup.warm_kernels(s)
    assert codes == [0, 0], codes
    assert np.array_equal(s.poses, before[0])
    assert np.array_equal(s.q_total, before[1])
    assert s.recorder.safety.min_pair_distance == before[2]
    assert s.step_index == 0
    _assert_same_run(s.run(), reference)
    print("same")
    """
)


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="no CPU affinity here")
def test_usable_cores_is_the_affinity_not_the_machine() -> None:
    """A process pinned to one CPU (as `taskset -c 0` or a container's CPU set would) may use
    one core, whatever the machine has: the count behind the warm-up's halves and the local
    dask cluster's size (`sim.cores`, one home for both)."""
    code = (
        "import os; os.sched_setaffinity(0, {min(os.sched_getaffinity(0))}); "
        "from anisocov.sim.cores import usable_cores; print(usable_cores())"
    )
    env = dict(os.environ, PYTHONPATH=SRC)
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "1"


@pytest.mark.skipif(not hasattr(os, "fork"), reason="the warm-up forks")
def test_the_copies_leave_the_run_as_it_was() -> None:
    """Both halves run to their end in their copies (exit 0: no exception in them), and the
    run afterwards is the run without the warm-up, bit for bit (its state untouched: the
    copies wrote only their own memory). In a fresh process: an earlier test of this session
    may have started numba's thread pool here, after which the warm-up rightly stays off."""
    if usable_cores() < 2:
        pytest.skip("one core: the warm-up does not run")
    env = dict(os.environ, PYTHONPATH=SRC)
    tests_dir = str(Path(__file__).resolve().parent)
    out = subprocess.run(
        [sys.executable, "-c", LEAVE, tests_dir], env=env, capture_output=True, text=True,
        timeout=600,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "same", out.stdout


@pytest.mark.skipif(not hasattr(os, "fork"), reason="the warm-up forks")
def test_a_copy_past_the_wait_is_killed_and_reaped(monkeypatch: pytest.MonkeyPatch) -> None:
    """With no time to wait, both copies are killed (SIGKILL) and reaped: no child of this
    process is left (waitpid finds none of them). (An earlier test of the session may have
    started numba's thread pool, which turns the warm-up off; the copies here are killed
    before they could need it, so the test says it has not.)"""
    if usable_cores() < 2:
        pytest.skip("one core: the warm-up does not run")
    monkeypatch.setattr(warmup, "_pool_started", lambda: False)
    pids: list[int] = []
    real_fork = os.fork

    def fork() -> int:
        pid = real_fork()
        if pid:
            pids.append(pid)
        return pid

    os.fork = fork  # type: ignore[assignment]
    try:
        codes = warmup.warm_kernels(_sim(), wait=0.0)
    finally:
        os.fork = real_fork
    assert len(pids) == 2
    assert all(c in (0, -signal.SIGKILL) for c in codes) and len(codes) == 2
    for pid in pids:
        with pytest.raises(ChildProcessError):
            os.waitpid(pid, os.WNOHANG)


def test_nothing_is_forked_where_it_cannot_pay() -> None:
    """The NumPy reference engine compiles nothing: no copies, no exit statuses."""
    sim = _sim("simulation.kernel=numpy")
    assert not warmup.worth_it(sim)
    assert warmup.warm_kernels(sim) == []


CHILD = textwrap.dedent(
    """
    import numba
    import numba.core.event as ev
    from anisocov import load_scenario
    from anisocov.sim import warmup
    from anisocov.sim.simulation import Simulation

    sim = Simulation(load_scenario("paper", ["domain.cell=0.5", "simulation.duration=20"]), 0)
    codes = warmup.warm_kernels(sim)
    with ev.install_recorder("numba:compile") as rec:
        sim.run()
        numba.njit(lambda x: x + 1)(1)  # compiled here: the recorder sees compiles
    names = [e.data["dispatcher"].py_func.__module__ for _, e in rec.buffer]
    print(codes, sorted({m for m in names if m.startswith("anisocov")}), "__main__" in names)
    """
)


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(os, "fork"), reason="the warm-up forks")
def test_with_an_empty_cache_the_copies_compile_what_the_run_needs(tmp_path: Path) -> None:
    """In a fresh process with an empty NUMBA_CACHE_DIR, after the warm-up the run (20 s of
    the paper's scenario: supervisor jumps, avoidance, the guard) compiles none of
    anisocov's kernels: the copies compiled them all and the run loads them from the cache
    (the recorder does see a compile: a function made in the run's process)."""
    if usable_cores() < 2:
        pytest.skip("one core: the warm-up does not run")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"), PYTHONPATH=SRC)
    out = subprocess.run(
        [sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, timeout=900
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[0, 0] [] True", out.stdout
    assert len(list((tmp_path / "cache").rglob("*.nbi"))) >= 10


REGISTRIES = textwrap.dedent(
    """
    import sys
    import numpy as np
    from anisocov.kernels import integrator
    from anisocov.sim import warmup

    loaded = warmup.load_registries()
    before = {m for m in sys.modules if m.startswith("numba")}
    integrator.moved_agents(np.zeros((4, 3)), np.eye(4, 3))  # a first compiled call
    new = sorted(m for m in sys.modules if m.startswith("numba") and m not in before)
    print(loaded, new)
    """
)


def test_the_registries_loaded_before_forking_are_what_a_first_call_loads() -> None:
    """`load_registries` (run by the parent before it forks the copies, so that they inherit
    it) does what a process's first compiled call does: in a fresh process, a first call after
    it imports none of numba's modules (without it, some 60: its typing and lowering
    registries)."""
    out = subprocess.run([sys.executable, "-c", REGISTRIES], capture_output=True, text=True,
                         check=True, env=dict(os.environ, PYTHONPATH=SRC)).stdout  # fmt: skip
    assert out.strip().splitlines()[-1] == "True []"
