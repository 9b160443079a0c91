"""Agents as processes over real Zenoh sessions on 127.0.0.1 (issue 29): `anisocov run
--distributed` writes the result.nc of `anisocov run` bit for bit; a killed agent's robot is
frozen and the run goes on; a restarted agent rejoins; a killed world stops its agents; an
asynchronous world is not stalled by a stopped agent. Every wait and subprocess is bounded
and every process this file starts is killed in `finally`."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

zenoh = pytest.importorskip("zenoh")

from anisocov.distributed import transport  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "MPLBACKEND": "Agg"}


def _cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "anisocov", *args], env=ENV, capture_output=True, text=True,
        timeout=timeout,
    )  # fmt: skip


def _start(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "anisocov", *args], env=ENV, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def _kill(*procs: subprocess.Popen[str]) -> None:
    for p in procs:
        if p.poll() is None:
            p.kill()
        p.communicate(timeout=10)


def _same(a: Path, b: Path) -> None:
    with xr.open_dataset(a / "result.nc") as da, xr.open_dataset(b / "result.nc") as db:
        assert set(da.variables) == set(db.variables)
        for v in da.variables:
            x, y = da[v].values, db[v].values
            assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), v
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    for k in set(sa) | set(sb):
        if "wall" not in k and "phase" not in k:
            assert sa[k] == sb[k], k


NETWORK = ["network.delay=0.05", "network.loss=0.1", "network.range=12.0", "network.period=0.1"]
"""The [network] of tests/test_distributed.py: 50 ms, 10 % loss, range 2R, a Q-delta every 2 dt."""


@pytest.mark.parametrize(
    ("name", "memory"),
    [("paper", "shared"), ("crowded", "own"), ("obstacles", "shared"), ("paper", "network")],
)
def test_run_distributed_writes_the_result_of_run(tmp_path, name, memory) -> None:
    """memory "network": the [network] above, whose agents send DELTA messages (the Q-deltas
    of `world.network`) that each receiver decides with `network.deliver`."""
    keys = NETWORK if memory == "network" else [f"coverage.memory='{memory}'"]
    sets = ["--set", "simulation.duration=3"] + [a for k in keys for a in ("--set", k)]
    one = _cli("run", name, *sets, "--no-figures", "-q", "--out", str(tmp_path / "one"))
    assert one.returncode == 0, one.stderr
    dist = _cli("run", name, *sets, "--no-figures", "--distributed", "--out", str(tmp_path / "d"))
    assert dist.returncode == 0, dist.stderr
    assert "distributed:" in dist.stdout and "steps/s" in dist.stdout
    _same(tmp_path / "one", tmp_path / "d")


class _Watch:
    """A client session of the test's own: counts the messages on agent i's key `what`."""

    def __init__(self, endpoint: str, run_id: str, i: int, what: str = "sense") -> None:
        self.session = transport.open_session("client", endpoint, listen=False)
        self.count = 0
        self._cv = threading.Condition()
        key = transport.keys(run_id).agent(i, what)
        self._sub = self.session.declare_subscriber(key, self._on)

    def _on(self, sample) -> None:
        with self._cv:
            self.count += 1
            self._cv.notify_all()

    def wait(self, count: int, timeout: float) -> bool:
        limit = time.monotonic() + timeout
        with self._cv:
            while self.count < count:
                left = limit - time.monotonic()
                if left <= 0:
                    return False
                self._cv.wait(left)
        return True

    def close(self) -> None:
        self._sub.undeclare()
        self.session.close()


def _world(tmp_path: Path, endpoint: str, run_id: str, *extra: str) -> subprocess.Popen[str]:
    return _start(
        "world", "paper", "--set", "coverage.memory='own'", "--no-figures", "--endpoint",
        endpoint, "--run-id", run_id, "--out", str(tmp_path / "w"), *extra,
    )  # fmt: skip


def _agent(endpoint: str, run_id: str, i: int, *extra: str) -> subprocess.Popen[str]:
    return _start("agent", "--id", str(i), "--endpoint", endpoint, "--run-id", run_id, *extra)


def _connect_watch(endpoint: str, run_id: str, i: int, what: str = "sense") -> _Watch:
    limit = time.monotonic() + 30
    while True:
        try:
            return _Watch(endpoint, run_id, i, what)
        except transport.TransportError:
            if time.monotonic() > limit:
                raise
            time.sleep(0.3)


def test_a_killed_agent_is_frozen_and_a_restarted_one_rejoins(tmp_path) -> None:
    """Agent 1 is killed (SIGKILL) after 30 steps: the world freezes robot 1 and goes on; a
    new `anisocov agent --id 1` rejoins (empty memory) and robot 1 moves again."""
    endpoint, run_id = transport.free_endpoint(), "kill-agent"
    world = _world(tmp_path, endpoint, run_id, "--set", "simulation.duration=60",
                   "--agent-timeout", "3")  # fmt: skip
    agents = [_agent(endpoint, run_id, i) for i in range(4)]
    watch = None
    again = None
    try:
        watch = _connect_watch(endpoint, run_id, 1)
        assert watch.wait(30, timeout=60), "the run did not start"
        agents[1].send_signal(signal.SIGKILL)
        agents[1].wait(timeout=10)
        time.sleep(0.3)  # the world runs on without agent 1 (and while the new one starts)
        again = _agent(endpoint, run_id, 1)  # at once: a quiet machine's world must not end first
        assert watch.wait(watch.count + 20, timeout=60), "agent 1 did not rejoin"
        _, err = world.communicate(timeout=90)
        assert world.returncode == 0, err
        assert "robot 1 frozen at step" in err
        for i in (0, 2, 3):
            agents[i].wait(timeout=20)
            assert agents[i].returncode == 0  # each ended on END
        again.wait(timeout=20)
        assert again.returncode == 0
        with xr.open_dataset(tmp_path / "w" / "result.nc") as ds:
            x = ds["pos_x"].transpose("time", "agent").values
            y = ds["pos_y"].transpose("time", "agent").values
        still = (np.diff(x[:, 1]) == 0) & (np.diff(y[:, 1]) == 0)
        assert still.sum() >= 10  # frozen for a while (>= 0.5 s at dt = 0.05)
        held = np.flatnonzero(still)
        assert np.any(~still[held[-1] + 1 :]) or np.any(~still[held[0] :])  # moved again
        assert not np.all(still[: held[0]])  # it moved before
        summary = json.loads((tmp_path / "w" / "summary.json").read_text())
        assert summary["min_pair_distance"] >= 3.0  # r = 3: nobody came closer
    finally:
        if watch is not None:
            watch.close()
        _kill(world, *agents, *([again] if again is not None else []))


def test_a_killed_world_stops_every_agent_within_its_timeout(tmp_path) -> None:
    """Two agents (each start-up costs seconds on a small machine; what is asserted is per
    agent): SIGKILL of the world, both exit with status 1 naming the world, in time."""
    endpoint, run_id = transport.free_endpoint(), "kill-world"
    world = _world(tmp_path, endpoint, run_id, "--set", "simulation.duration=600",
                   "--set", "agents.count=2")  # fmt: skip
    agents = [_agent(endpoint, run_id, i, "--world-timeout", "10") for i in range(2)]
    watch = None
    try:
        watch = _connect_watch(endpoint, run_id, 0)
        assert watch.wait(20, timeout=60), "the run did not start"
        world.send_signal(signal.SIGKILL)
        killed = time.monotonic()
        for p in agents:
            p.wait(timeout=transport.WORLD_TIMEOUT_S + 5)
        took = time.monotonic() - killed
        assert took < transport.WORLD_TIMEOUT_S + 5
        for p in agents:
            _, err = p.communicate(timeout=5)
            assert p.returncode == 1 and "world" in err, err
    finally:
        if watch is not None:
            watch.close()
        _kill(world, *agents)


def test_an_async_world_is_not_stalled_by_a_stopped_agent(tmp_path) -> None:
    """--async at 2 x real time for 6 simulated s, two agents: agent 0 is stopped (SIGSTOP)
    once it has commanded; the world steps on at its rate (about 3 s of wall time in all, not
    the agent's timeouts), holds robot 0 still once its command is 0.25 s old and drives the
    other."""
    endpoint, run_id = transport.free_endpoint(), "async"
    world = _world(tmp_path, endpoint, run_id, "--set", "simulation.duration=6", "--async",
                   "--rate", "2", "--agent-timeout", "0.25", "--set", "agents.count=2")  # fmt: skip
    agents = [_agent(endpoint, run_id, i) for i in range(2)]
    watch = None
    try:
        watch = _connect_watch(endpoint, run_id, 0, "cmd")
        assert watch.wait(5, timeout=60), "agent 0 did not command"
        agents[0].send_signal(signal.SIGSTOP)
        stopped = time.monotonic()
        _, err = world.communicate(timeout=60)
        assert world.returncode == 0, err
        assert time.monotonic() - stopped < 3.0 + 5.0  # at most the run's 3 s, plus writing
        summary = json.loads((tmp_path / "w" / "summary.json").read_text())
        assert summary["t_final"] == pytest.approx(6.0)
        assert summary["min_pair_distance"] >= 3.0
        with xr.open_dataset(tmp_path / "w" / "result.nc") as ds:
            x = ds["pos_x"].transpose("time", "agent").values
            y = ds["pos_y"].transpose("time", "agent").values
        assert np.all(x[-20:, 0] == x[-1, 0]) and np.all(y[-20:, 0] == y[-1, 0])
        assert not np.all(x[-20:, 1] == x[-1, 1]), "the agent that answers drives its robot"
    finally:
        if watch is not None:
            watch.close()
        if agents[0].poll() is None:
            agents[0].send_signal(signal.SIGCONT)
        _kill(world, *agents)


def test_bad_input_is_one_error_line(tmp_path) -> None:
    r = _cli("agent", "--id", "0", "--endpoint", "udp/1.2.3.4", "--run-id", "x", timeout=30)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "anisocov: error: endpoint 'udp/1.2.3.4' is not of the form tcp/<host>:<port> "
        "(e.g. tcp/127.0.0.1:7447)"
    ]
    r = _cli("run", "paper", "--distributed", "--set", "policy.name='cvt'", "--out",
             str(tmp_path / "x"), timeout=60)  # fmt: skip
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("anisocov: error: policy.name = 'cvt'")
