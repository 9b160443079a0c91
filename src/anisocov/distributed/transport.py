"""The Zenoh transport: the world's side (`ZenohExchange`, a `world.Exchange`) and an agent
process's loop (`run_agent`).

Sessions: the world opens a Zenoh *router* that listens on one explicit endpoint
(tcp/127.0.0.1:<port> by default, the port chosen free by the OS when none is given); each
agent opens a *client* session that connects to it. Multicast scouting and gossip are off:
nothing is discovered, every link is one the endpoints name. Key expressions, under
`anisocov/<run>/` (docs/distributed.md, "Key expressions"):

    world/setup          queryable: the run's scenario (JSON of its validated fields) and seed
    world/alive          liveliness token of the world
    world/end            END: the run has ended (agents exit 0)
    agent/<i>/alive      liveliness token of agent i
    agent/<i>/hello      HELLO: agent i is ready (its incarnation)
    agent/<i>/sense      SENSE: world -> agent i, every (sub-)step
    agent/<i>/cmd        CMD: agent i -> world
    agent/<i>/memory     MEMORY: agent i -> every agent (shared memory), or DELTA (a
                         [network]: its Q-delta every period)

Every wait is bounded: a lock-step world waits `agent_timeout` seconds for a command (longer,
`start_timeout`, at step 0; an agent loads its kernels before its HELLO), then freezes the
silent robot; a killed agent's liveliness token goes at once, and the world stops waiting
for it. An asynchronous world never waits: it drives each robot with its agent's latest
command, and holds a robot still (u = omega = 0) while that command is older than
`agent_timeout` seconds of wall time. An agent waits `world_timeout` seconds for its next
SENSE and exits when it does not come, or at once when the world's liveliness token goes.
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import socket
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import codec

AGENT_TIMEOUT_S = 5.0
"""How long a lock-step world waits for an agent's command before it freezes that robot [s]."""
START_TIMEOUT_S = 120.0
"""How long the world waits for every agent's HELLO, and for the first step's commands [s]."""
WORLD_TIMEOUT_S = 10.0
"""How long an agent waits for the world's next message before it stops and exits [s]."""
CONNECT_TIMEOUT_S = 30.0
"""How long an agent tries to reach the world's endpoint and fetch the run's setup [s]."""
PEER_TIMEOUT_S = 5.0
"""How long an agent waits for a live peer's message of the step (shared memory: every step; a
[network]: the steps a period ends) [s]."""


class TransportError(RuntimeError):
    """A session that cannot open, a world that cannot be reached, a setup that is not ours."""


def zenoh_module() -> Any:
    """`zenoh` (the `distributed` extra), or TransportError saying how to install it."""
    try:
        import zenoh
    except ImportError:
        raise TransportError(
            "agents as processes need Zenoh: pip install 'anisocov[distributed]' "
            "(eclipse-zenoh >= 1.0)"
        ) from None
    return zenoh


def free_endpoint(host: str = "127.0.0.1") -> str:
    """tcp/<host>:<port> with a port the OS has just reported free."""
    with socket.socket() as s:
        s.bind((host, 0))
        port = s.getsockname()[1]
    return f"tcp/{host}:{port}"


def check_endpoint(endpoint: str) -> str:
    """The endpoint if it has the form tcp/<host>:<port>; ValueError naming what is allowed."""
    proto, _, rest = endpoint.partition("/")
    host, _, port = rest.rpartition(":")
    if proto != "tcp" or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(
            f"endpoint '{endpoint}' is not of the form tcp/<host>:<port> (e.g. tcp/127.0.0.1:7447)"
        )
    return endpoint


def check_run_id(run_id: str) -> str:
    """The run id if it is a non-empty key chunk (letters, digits, '-', '_', '.')."""
    if not run_id or not all(c.isalnum() or c in "-_." for c in run_id) or len(run_id) > 64:
        raise ValueError(
            f"run id '{run_id}' must be 1 to 64 letters, digits, '-', '_' or '.' "
            "(one chunk of a Zenoh key expression)"
        )
    return run_id


def open_session(mode: str, endpoint: str, listen: bool) -> Any:
    """A Zenoh session in `mode` ("router" or "client") that listens on (router) or connects
    to (client) `endpoint` only; multicast scouting and gossip off."""
    zenoh = zenoh_module()
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/gossip/enabled", "false")
    key = "listen/endpoints" if listen else "connect/endpoints"
    cfg.insert_json5(key, json.dumps([endpoint]))
    if not listen:
        cfg.insert_json5("connect/timeout_ms", "2000")
    try:
        return zenoh.open(cfg)
    except Exception as err:  # zenoh.ZError: the endpoint cannot be bound or reached
        raise TransportError(f"cannot open a Zenoh {mode} session on {endpoint}: {err}") from None


def keys(run_id: str) -> Keys:
    return Keys(f"anisocov/{run_id}")


@dataclass(frozen=True)
class Keys:
    """The run's key expressions (module docstring)."""

    root: str

    @property
    def setup(self) -> str:
        return f"{self.root}/world/setup"

    @property
    def world_alive(self) -> str:
        return f"{self.root}/world/alive"

    @property
    def end(self) -> str:
        return f"{self.root}/world/end"

    def agent(self, i: int | str, what: str) -> str:
        return f"{self.root}/agent/{i}/{what}"


def _agent_of(key: str) -> int | None:
    """i of a key expression .../agent/<i>/..., or None."""
    parts = str(key).split("/")
    try:
        return int(parts[parts.index("agent") + 1])
    except (ValueError, IndexError):
        return None


def _bytes(sample: Any) -> bytes:
    return bytes(sample.payload.to_bytes())


class ZenohExchange:
    """The world's side of the transport (`world.Exchange`): a router session on `endpoint`,
    the setup queryable, the agents' HELLO, CMD and liveliness.

    lockstep: wait for every live agent's command each (sub-)step (else: use each agent's
    latest command, never waiting; `rate` then paces the steps at rate x real time).
    bytes_sent: payload bytes the world published; per_agent_bytes: (N,) bytes each agent
    published (CMD, HELLO and MEMORY, counted when the world receives them; a MEMORY message
    counts once, not once per receiver)."""

    def __init__(
        self,
        endpoint: str,
        run_id: str,
        setup_json: str,
        n: int,
        dt: float,
        lockstep: bool = True,
        rate: float = 1.0,
        agent_timeout: float = AGENT_TIMEOUT_S,
        start_timeout: float = START_TIMEOUT_S,
    ) -> None:
        zenoh = zenoh_module()
        self.n, self.dt, self.lockstep, self.rate = n, dt, lockstep, rate
        self.agent_timeout, self.start_timeout = agent_timeout, start_timeout
        self.keys = k = keys(check_run_id(run_id))
        self.endpoint = check_endpoint(endpoint)
        self.session = open_session("router", endpoint, listen=True)
        self._cv = threading.Condition()
        self._cmds: dict[int, codec.Command] = {}  # agent -> its latest command
        self._latest: dict[int, codec.Command] = {}
        self._arrived: dict[int, float] = {}  # agent -> when its latest command came (wall)
        self._incarnation = np.full(n, -1, dtype=np.int64)  # of the agent now live, -1: none
        self._hello: dict[int, int] = {}  # agent -> incarnation said hello, not yet joined
        self._gone: set[int] = set()  # liveliness lost since the last step began
        self.live = np.zeros(n, dtype=bool)
        self.bytes_sent = 0
        self.per_agent_bytes = np.zeros(n, dtype=np.int64)
        self.frozen_events: list[tuple[int, int, str]] = []  # (step, agent, why)
        self._t0: float | None = None
        self._setup_reply = setup_json.encode()
        self._decls = [
            self.session.declare_queryable(k.setup, self._on_query),
            self.session.declare_subscriber(k.agent("*", "cmd"), self._on_cmd),
            self.session.declare_subscriber(k.agent("*", "hello"), self._on_hello),
            self.session.declare_subscriber(k.agent("*", "memory"), self._on_memory),
            self.session.liveliness().declare_subscriber(
                k.agent("*", "alive"), self._on_alive, history=True
            ),
        ]
        self._token = self.session.liveliness().declare_token(k.world_alive)
        self._pubs = [self.session.declare_publisher(k.agent(i, "sense")) for i in range(n)]
        self._zenoh = zenoh

    # ---------------------------------------------------------------- callbacks (threads)

    def _on_query(self, query: Any) -> None:
        query.reply(self.keys.setup, self._setup_reply)

    def _on_cmd(self, sample: Any) -> None:
        try:
            data = _bytes(sample)
            c = codec.decode_cmd(data)
        except codec.MessageError:
            return  # not ours: ignored
        i = _agent_of(sample.key_expr)
        if i is None or not 0 <= i < self.n:
            return
        with self._cv:
            self.per_agent_bytes[i] += len(data)
            if c.incarnation == self._incarnation[i]:
                self._cmds[i] = c
                self._latest[i] = c
                self._arrived[i] = time.monotonic()
                self._cv.notify_all()

    def _on_hello(self, sample: Any) -> None:
        try:
            data = _bytes(sample)
            i, inc = codec.decode_hello(data)
        except codec.MessageError:
            return
        if not 0 <= i < self.n:
            return
        with self._cv:
            self.per_agent_bytes[i] += len(data)
            if inc != self._incarnation[i]:
                self._hello[i] = inc
                self._cv.notify_all()

    def _on_memory(self, sample: Any) -> None:
        i = _agent_of(sample.key_expr)
        if i is not None and 0 <= i < self.n:
            with self._cv:
                self.per_agent_bytes[i] += len(sample.payload.to_bytes())

    def _on_alive(self, sample: Any) -> None:
        i = _agent_of(sample.key_expr)
        if i is None or not 0 <= i < self.n:
            return
        if sample.kind == self._zenoh.SampleKind.DELETE:
            with self._cv:
                self._gone.add(i)
                self._cv.notify_all()

    # ------------------------------------------------------------------ the Exchange

    def wait_for_agents(self, timeout: float | None = None) -> None:
        """Block until every agent has said HELLO (TransportError after `start_timeout`)."""
        limit = time.monotonic() + (self.start_timeout if timeout is None else timeout)
        with self._cv:
            while len(self._hello) < self.n:
                left = limit - time.monotonic()
                if left <= 0:
                    missing = sorted(set(range(self.n)) - set(self._hello))
                    raise TransportError(
                        f"agents {missing} did not say hello within {self.start_timeout:g} s"
                    )
                self._cv.wait(left)

    def begin(self, step: int) -> tuple[np.ndarray, np.ndarray]:
        first = np.zeros(self.n, dtype=bool)
        with self._cv:
            for i in self._gone:
                if self.live[i]:
                    self._freeze(step, i, "its liveliness token went (the process ended)")
            self._gone.clear()
            for i, inc in self._hello.items():
                self._incarnation[i] = inc
                self.live[i] = True
                first[i] = True
                self._latest.pop(i, None)
            self._hello.clear()
            self._cmds.clear()
            live = self.live.copy()
        if not self.lockstep:
            self._pace(step)
        return live, first

    def _freeze(self, step: int, i: int, why: str) -> None:
        self.live[i] = False
        self._incarnation[i] = -1
        self._latest.pop(i, None)
        self.frozen_events.append((step, i, why))

    def _pace(self, step: int) -> None:
        """Asynchronous mode: step k starts no earlier than k dt / rate after step 0."""
        now = time.monotonic()
        if self._t0 is None:
            self._t0 = now - step * self.dt / self.rate
        wait = self._t0 + step * self.dt / self.rate - now
        if wait > 0:
            time.sleep(wait)

    def round(self, senses: dict[int, codec.Sense]) -> dict[int, codec.Command]:
        sub = next(iter(senses.values())).sub if senses else 0
        if self.lockstep or sub == 0:
            for i, m in senses.items():
                data = codec.encode_sense(m)
                self._pubs[i].put(data)
                self.bytes_sent += len(data)
        if not self.lockstep:  # the latest commands, none older than agent_timeout
            fresh = time.monotonic() - self.agent_timeout
            with self._cv:
                return {
                    i: c for i, c in self._latest.items()
                    if i in senses and self._arrived.get(i, -np.inf) >= fresh
                }  # fmt: skip
        step = next(iter(senses.values())).step if senses else 0
        timeout = self.start_timeout if step == 0 else self.agent_timeout
        limit = time.monotonic() + timeout
        with self._cv:
            while True:
                for i in self._gone & set(senses):
                    if self.live[i]:
                        self._freeze(step, i, "its liveliness token went (the process ended)")
                waiting = [i for i in senses if self.live[i] and not self._answered(i, step, sub)]
                if not waiting:
                    break
                left = limit - time.monotonic()
                if left <= 0:
                    for i in waiting:
                        self._freeze(step, i, f"no command within {timeout:g} s")
                    break
                self._cv.wait(left)
            return {i: self._cmds[i] for i in senses if self.live[i] and i in self._cmds}

    def _answered(self, i: int, step: int, sub: int) -> bool:
        c = self._cmds.get(i)
        return c is not None and (c.step, c.sub) == (step, sub)

    def end(self, step: int) -> None:
        """Tell every agent the run has ended."""
        self.session.put(self.keys.end, codec.encode_end(step))

    def close(self) -> None:
        for d in self._decls:
            with contextlib.suppress(Exception):  # what may already be closed
                d.undeclare()
        self.session.close()


# ------------------------------------------------------------------------- the agent


class WorldGone(RuntimeError):
    """The world ended without END (killed) or went silent past the agent's timeout."""


def fetch_setup(session: Any, k: Keys, timeout: float) -> dict[str, Any]:
    """The run's setup from the world's queryable (retried until `timeout`)."""
    limit = time.monotonic() + timeout
    while time.monotonic() < limit:
        for reply in session.get(k.setup, timeout=2.0):
            if reply.ok is not None:
                try:
                    data = json.loads(bytes(reply.ok.payload.to_bytes()).decode())
                except (ValueError, UnicodeDecodeError):
                    raise TransportError("the world's setup reply is not JSON") from None
                if not isinstance(data, dict) or "scenario" not in data or "seed" not in data:
                    raise TransportError("the world's setup reply lacks a scenario and seed")
                return data
        time.sleep(0.2)
    raise TransportError(f"no world answered at {k.setup} within {timeout:g} s")


def run_agent(
    endpoint: str,
    run_id: str,
    agent: int,
    world_timeout: float = WORLD_TIMEOUT_S,
    connect_timeout: float = CONNECT_TIMEOUT_S,
    trust_code: bool = False,
    deliver: Any = None,
) -> str:
    """Agent `agent`'s process: connect, fetch the setup, say HELLO, answer every SENSE until
    END ("end"); raises WorldGone when the world is killed or silent for `world_timeout`.
    deliver: the network model of the MEMORY messages it receives (`agent.Deliver`; None:
    `agent.perfect_link`)."""
    from ..config.scenario import Scenario
    from .agent import AgentNode

    k = keys(check_run_id(run_id))
    check_endpoint(endpoint)
    limit = time.monotonic() + connect_timeout
    while True:
        try:
            session = open_session("client", endpoint, listen=False)
            break
        except TransportError:
            if time.monotonic() > limit:
                raise
            time.sleep(0.5)
    try:
        setup = fetch_setup(session, k, max(1.0, limit - time.monotonic()))
        scenario = Scenario.model_validate(setup["scenario"])
        lockstep = bool(setup.get("lockstep", True))
        incarnation = (os.getpid() << 8 ^ int(time.time() * 1000)) & 0xFFFFFFFF
        node = AgentNode(scenario, int(setup["seed"]), agent, incarnation, trust_code)
        if deliver is not None:
            node.deliver = deliver
        node.warm()
        return _serve(session, k, node, lockstep, world_timeout)
    finally:
        session.close()


def _serve(session: Any, k: Keys, node: Any, lockstep: bool, world_timeout: float) -> str:
    zenoh = zenoh_module()
    senses: queue.Queue[codec.Sense | str] = queue.Queue()
    news: dict[int, dict[int, codec.News]] = {}  # step -> sender -> message
    cv = threading.Condition()
    i = node.i

    def on_sense(sample: Any) -> None:
        try:
            senses.put(codec.decode_sense(_bytes(sample)))
        except codec.MessageError:
            pass

    def on_memory(sample: Any) -> None:
        try:
            m = codec.decode_news(_bytes(sample))
        except codec.MessageError:
            return
        with cv:
            news.setdefault(m.step, {})[m.sender] = m
            cv.notify_all()

    def on_end(sample: Any) -> None:
        senses.put("end")

    world_seen = threading.Event()

    def on_world(sample: Any) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:
            senses.put("gone")
        else:
            world_seen.set()

    decls = [
        session.declare_subscriber(k.agent(i, "sense"), on_sense),
        session.declare_subscriber(k.end, on_end),
        session.liveliness().declare_subscriber(k.world_alive, on_world, history=True),
    ]
    if node.listens:
        decls.append(session.declare_subscriber(k.agent("*", "memory"), on_memory))
    token = session.liveliness().declare_token(k.agent(i, "alive"))
    cmd_pub = session.declare_publisher(k.agent(i, "cmd"))
    mem_pub = session.declare_publisher(k.agent(i, "memory"))
    hello = codec.encode_hello(i, node.incarnation)
    first_wait = START_TIMEOUT_S
    try:
        got: codec.Sense | str | None = None
        began = time.monotonic()
        while got is None:  # HELLO until the first SENSE (the world may not listen yet)
            session.put(k.agent(i, "hello"), hello)
            try:
                got = senses.get(timeout=0.5)
            except queue.Empty:
                waited = time.monotonic() - began
                if waited > first_wait:
                    raise WorldGone(f"no SENSE within {first_wait:g} s of HELLO") from None
                if waited > world_timeout and not world_seen.is_set():
                    raise WorldGone(
                        f"the world's liveliness token was not there within {world_timeout:g} s"
                    ) from None
        while True:
            if got == "end":
                return "end"
            if got == "gone":
                raise WorldGone("the world's liveliness token went (the world ended)")
            assert isinstance(got, codec.Sense)
            m = got
            if not lockstep:  # the latest SENSE only: a slow agent skips what it missed
                while not senses.empty():
                    nxt = senses.get_nowait()
                    if isinstance(nxt, str):
                        got = nxt
                        break
                    m = nxt
                if isinstance(got, str):
                    continue
            if m.sub == 0 or not lockstep:
                mem = node.sense(m)
                if mem is not None:
                    mem_pub.put(codec.encode_news(mem))
                if node.listens:
                    _absorb_news(node, m, news, cv, lockstep and node.expects(m.step))
                cmd = node.command()
            else:
                cmd = node.react(m)
            cmd_pub.put(codec.encode_cmd(cmd))
            try:
                got = senses.get(timeout=world_timeout)
            except queue.Empty:
                raise WorldGone(f"no message from the world within {world_timeout:g} s") from None
    finally:
        token.undeclare()
        for d in decls:
            d.undeclare()


def _absorb_news(
    node: Any,
    m: codec.Sense,
    news: dict[int, dict[int, codec.News]],
    cv: threading.Condition,
    wait: bool,
) -> None:
    """Give the node its peers' messages of step m.step (wait: lock-step at a step every live
    peer sends at, wait for each, `PEER_TIMEOUT_S`) or of the steps up to it that have arrived
    (shared memory: the latest per sender; Q-deltas: every one, in (step, sender) order)."""
    peers = {j for j in np.flatnonzero(m.live).tolist() if j != node.i}
    limit = time.monotonic() + PEER_TIMEOUT_S
    got: list[codec.News] = []
    with cv:
        if wait:
            while not peers <= set(news.get(m.step, {})):
                left = limit - time.monotonic()
                if left <= 0:
                    break
                cv.wait(left)
            now = news.pop(m.step, {})
            got = [now[j] for j in sorted(now)]
        else:
            latest: dict[int, codec.News] = {}
            for s in sorted(s for s in news if s <= m.step):
                step_news = news.pop(s)
                for j in sorted(step_news):
                    if isinstance(step_news[j], codec.DeltaNews):
                        got.append(step_news[j])
                    else:
                        latest[j] = step_news[j]
            got += [latest[j] for j in sorted(latest)]
        for s in [s for s in news if s < m.step]:
            del news[s]
    for item in got:
        node.absorb(item)


__all__ = [
    "AGENT_TIMEOUT_S", "CONNECT_TIMEOUT_S", "PEER_TIMEOUT_S", "START_TIMEOUT_S",
    "WORLD_TIMEOUT_S", "Keys", "TransportError", "WorldGone", "ZenohExchange",
    "check_endpoint", "check_run_id", "fetch_setup", "free_endpoint", "keys", "open_session",
    "run_agent", "zenoh_module",
]  # fmt: skip
