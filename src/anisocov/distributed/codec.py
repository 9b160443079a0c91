"""The messages between the world and the agent processes, in a compact binary layout.

Every message is little-endian: a 12-byte header `<2sBBIHH` (magic b"AZ", layout version,
kind, step k (u32), sub-step (u16), flags (u16)), then the kind's body. Nothing received is
unpickled or evaluated: bodies are `struct` fields and raw float64/int32/uint8 arrays
(`numpy.frombuffer`), and every length is checked against the bytes there are, so a malformed
message raises `MessageError` and runs no code. The layouts are documented in
docs/distributed.md ("Messages").

- SENSE (world -> agent i, once per (sub-)step): `<12d` close pose (3), pose (3), seen pose
  (3), applied [u, omega] (2), its speed u (1); then `<HH` K neighbours and their flags, the
  (K, 2) positions, (K,) headings, speeds, radius, safety float64, optionally (K,) omni uint8
  and (K,) detection float64 (`Neighbours`); then `<H` N and the live mask (N bytes, 1: the
  world expects that agent's messages this step).
- CMD (agent i -> world): `<ddbI` u, omega, mode, the agent's incarnation.
- MEMORY (agent i -> every agent, shared memory only): `<HIIddd` sender, incarnation, its
  message number seq, the simulated time sent t_send [s] and the sender's position x, y [m]
  (what a network model needs: `agent.Deliver`), then up to two footprint samples (flags
  CLOSE, JUMP): `<I` k, k int32 flat cells, k float64 S values.
- DELTA (agent i -> every agent, under a `[network]`): `<Idd` incarnation and the sender's
  position x, y [m] when it sent, then the Q-delta message of `world.network` (its own
  24-byte header: sender, seq, t; k int32 cells, k float64 amounts): 12 + 20 + 24 + 12 k
  bytes.
- HELLO (agent i -> world): `<HI` id and incarnation. END (world -> all): no body.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from ..model.control import Neighbours
from ..model.geometry import FloatArray
from ..world import network

MAGIC = b"AZ"
VERSION = 1
HEADER = struct.Struct("<2sBBIHH")

SENSE, CMD, MEMORY, HELLO, END, DELTA = 1, 2, 3, 4, 5, 6
KINDS = {SENSE: "sense", CMD: "cmd", MEMORY: "memory", HELLO: "hello", END: "end", DELTA: "delta"}

# SENSE flags
ACTIVE = 1  # the robot's actuators work (not frozen by a fault)
RESEND = 2  # every agent sends its current sample this step (a peer has (re)joined)
FIRST = 4  # the agent's first step (start or rejoin): sample, no closing deposit
# MEMORY flags
CLOSE = 1  # the sample after the move of step k-1 (or the first sample)
JUMP = 2  # the sample after the supervisor's jump at step k

_SENSE_POSES = struct.Struct("<12d")
_COUNT = struct.Struct("<HH")
_NB_OMNI, _NB_DETECTION = 1, 2
_CMD = struct.Struct("<ddbI")
_WHO = struct.Struct("<HI")
_MEM = struct.Struct("<HIIddd")
_DELTA = struct.Struct("<Idd")
_K = struct.Struct("<I")
_N = struct.Struct("<H")


class MessageError(ValueError):
    """A message that is not one of ours (wrong magic, version, kind or length)."""


@dataclass(frozen=True)
class Header:
    kind: int
    step: int
    sub: int
    flags: int


@dataclass
class Sense:
    """What the world tells agent i at step k, sub-step `sub`: its poses ((3,) each: after the
    move of step k-1, now (after any supervisor jump), as its sensors see it), the [u, omega]
    it drove last step, its speed u as neighbours observe it, the neighbours inside its S_i and
    the live mask (N,) bool of the agents whose memory messages to expect."""

    step: int
    sub: int
    flags: int
    close_pose: FloatArray
    pose: FloatArray
    seen: FloatArray
    applied: FloatArray
    speed: float
    neighbours: Neighbours | None
    live: np.ndarray


@dataclass(frozen=True)
class Command:
    """Agent i's answer for step k, sub-step `sub`: u, omega, mode, its incarnation."""

    step: int
    sub: int
    u: float
    omega: float
    mode: int
    incarnation: int


@dataclass
class Sample:
    """A footprint sample: flat cells (k,) int32 and S there (k,) float64."""

    idx: np.ndarray
    s: FloatArray


@dataclass
class Memory:
    """Agent `sender`'s footprint news at step k: its closing and/or jump sample; seq its
    number among the sender's MEMORY messages, t_send the simulated time it was sent [s],
    position (2,) where the sender was then [m]."""

    step: int
    sender: int
    incarnation: int
    close: Sample | None
    jump: Sample | None
    seq: int = 0
    t_send: float = 0.0
    position: tuple[float, float] = (0.0, 0.0)


@dataclass
class DeltaNews:
    """Agent `sender`'s Q-delta at step k (under a `[network]`): its incarnation, position (2,)
    where it was when it sent [m] (the range check's), and the `network.Delta` (sender, seq,
    t_send, the cells and amounts its deposits added since its previous message)."""

    step: int
    incarnation: int
    position: tuple[float, float]
    delta: network.Delta

    @property
    def sender(self) -> int:
        return self.delta.sender


def header(data: bytes) -> Header:
    """The header of a message; MessageError if it is not one of ours."""
    if len(data) < HEADER.size:
        raise MessageError(f"a message of {len(data)} bytes is shorter than its header")
    magic, version, kind, step, sub, flags = HEADER.unpack_from(data)
    if magic != MAGIC or version != VERSION:
        raise MessageError(f"not an anisocov message (magic {magic!r}, version {version})")
    if kind not in KINDS:
        raise MessageError(f"unknown message kind {kind}")
    return Header(kind, step, sub, flags)


def _head(kind: int, step: int, sub: int, flags: int) -> bytes:
    return HEADER.pack(MAGIC, VERSION, kind, step, sub, flags)


class _Reader:
    def __init__(self, data: bytes, offset: int) -> None:
        self.data, self.at = data, offset

    def take(self, fmt: struct.Struct) -> tuple[object, ...]:
        if self.at + fmt.size > len(self.data):
            raise MessageError("message truncated")
        out = fmt.unpack_from(self.data, self.at)
        self.at += fmt.size
        return out

    def array(self, dtype: str, count: int) -> np.ndarray:
        nbytes = np.dtype(dtype).itemsize * count
        if self.at + nbytes > len(self.data):
            raise MessageError("message truncated")
        out = np.frombuffer(self.data, dtype=dtype, count=count, offset=self.at).copy()
        self.at += nbytes
        return out

    def done(self) -> None:
        if self.at != len(self.data):
            raise MessageError(f"{len(self.data) - self.at} bytes after the message's end")


def _opened(data: bytes, kind: int) -> tuple[Header, _Reader]:
    """The header of a message that must be of `kind`, and a reader at its body; MessageError
    naming the kind expected and the kind found otherwise."""
    h = header(data)
    if h.kind != kind:
        raise MessageError(f"expected a {KINDS[kind]} message, got {KINDS[h.kind]}")
    return h, _Reader(data, HEADER.size)


def encode_sense(m: Sense) -> bytes:
    nb = m.neighbours
    parts = [
        _head(SENSE, m.step, m.sub, m.flags),
        _SENSE_POSES.pack(*m.close_pose, *m.pose, *m.seen, *m.applied, m.speed),
    ]
    if nb is None or len(nb) == 0:
        parts.append(_COUNT.pack(0, 0))
    else:
        fl = (_NB_OMNI if nb.omni is not None else 0) | (
            _NB_DETECTION if nb.detection is not None else 0
        )
        parts.append(_COUNT.pack(len(nb), fl))
        for a in (nb.positions, nb.headings, nb.speeds, nb.radius, nb.safety):
            parts.append(np.ascontiguousarray(a, dtype="<f8").tobytes())
        if nb.omni is not None:
            parts.append(np.ascontiguousarray(nb.omni, dtype=np.uint8).tobytes())
        if nb.detection is not None:
            parts.append(np.ascontiguousarray(nb.detection, dtype="<f8").tobytes())
    parts.append(_N.pack(m.live.shape[0]))
    parts.append(np.ascontiguousarray(m.live, dtype=np.uint8).tobytes())
    return b"".join(parts)


def decode_sense(data: bytes) -> Sense:
    h, r = _opened(data, SENSE)
    v = np.array(r.take(_SENSE_POSES), dtype=float)
    k, fl = r.take(_COUNT)
    assert isinstance(k, int) and isinstance(fl, int)
    nb = None
    if k:
        pos = r.array("<f8", 2 * k).reshape(k, 2)
        head, spd, rad, saf = (r.array("<f8", k) for _ in range(4))
        omni = r.array("u1", k).astype(bool) if fl & _NB_OMNI else None
        det = r.array("<f8", k) if fl & _NB_DETECTION else None
        nb = Neighbours(pos, head, spd, rad, saf, omni, det)
        for a in (nb.positions, nb.headings, nb.speeds, nb.radius, nb.safety, omni, det):
            if a is not None:
                a.flags.writeable = False  # as perception's own (read-only arrays)
    (n,) = r.take(_N)
    assert isinstance(n, int)
    live = r.array("u1", n).astype(bool)
    r.done()
    return Sense(h.step, h.sub, h.flags, v[0:3], v[3:6], v[6:9], v[9:11], float(v[11]), nb, live)


def encode_cmd(c: Command) -> bytes:
    return _head(CMD, c.step, c.sub, 0) + _CMD.pack(c.u, c.omega, c.mode, c.incarnation)


def decode_cmd(data: bytes) -> Command:
    h, r = _opened(data, CMD)
    u, w, mode, inc = r.take(_CMD)
    r.done()
    assert isinstance(u, float) and isinstance(w, float)
    assert isinstance(mode, int) and isinstance(inc, int)
    return Command(h.step, h.sub, u, w, mode, inc)


def encode_memory(m: Memory) -> bytes:
    flags = (CLOSE if m.close is not None else 0) | (JUMP if m.jump is not None else 0)
    x, y = m.position
    parts = [
        _head(MEMORY, m.step, 0, flags),
        _MEM.pack(m.sender, m.incarnation, m.seq, m.t_send, x, y),
    ]
    for smp in (m.close, m.jump):
        if smp is not None:
            parts.append(_K.pack(smp.idx.shape[0]))
            parts.append(np.ascontiguousarray(smp.idx, dtype="<i4").tobytes())
            parts.append(np.ascontiguousarray(smp.s, dtype="<f8").tobytes())
    return b"".join(parts)


def decode_memory(data: bytes) -> Memory:
    h, r = _opened(data, MEMORY)
    sender, inc, seq, t_send, x, y = r.take(_MEM)
    assert isinstance(sender, int) and isinstance(inc, int) and isinstance(seq, int)
    assert isinstance(t_send, float) and isinstance(x, float) and isinstance(y, float)
    samples: list[Sample | None] = []
    for bit in (CLOSE, JUMP):
        if h.flags & bit:
            (k,) = r.take(_K)
            assert isinstance(k, int)
            samples.append(Sample(r.array("<i4", k), r.array("<f8", k)))
        else:
            samples.append(None)
    r.done()
    return Memory(h.step, sender, inc, samples[0], samples[1], seq, t_send, (x, y))


def encode_delta(m: DeltaNews) -> bytes:
    d = m.delta
    return b"".join((
        _head(DELTA, m.step, 0, 0),
        _DELTA.pack(m.incarnation, *m.position),
        network.encode_delta(d.indices, d.values, d.sender, d.seq, d.t),
    ))  # fmt: skip


def decode_delta(data: bytes) -> DeltaNews:
    h, r = _opened(data, DELTA)
    inc, x, y = r.take(_DELTA)
    assert isinstance(inc, int) and isinstance(x, float) and isinstance(y, float)
    try:
        d = network.decode_delta(data[r.at :])
    except ValueError as err:
        raise MessageError(str(err)) from None
    return DeltaNews(h.step, inc, (x, y), d)


News = Memory | DeltaNews
"""What an agent tells its peers: a footprint sample (shared memory) or a Q-delta."""


def encode_news(m: News) -> bytes:
    """`encode_memory` or `encode_delta`, by the message's type."""
    return encode_delta(m) if isinstance(m, DeltaNews) else encode_memory(m)


def decode_news(data: bytes) -> News:
    """`decode_memory` or `decode_delta`, by the header's kind (MessageError for others)."""
    return decode_delta(data) if header(data).kind == DELTA else decode_memory(data)


def encode_hello(agent: int, incarnation: int) -> bytes:
    return _head(HELLO, 0, 0, 0) + _WHO.pack(agent, incarnation)


def decode_hello(data: bytes) -> tuple[int, int]:
    _, r = _opened(data, HELLO)
    agent, inc = r.take(_WHO)
    r.done()
    assert isinstance(agent, int) and isinstance(inc, int)
    return agent, inc


def encode_end(step: int) -> bytes:
    return _head(END, step, 0, 0)


__all__ = [
    "ACTIVE", "CLOSE", "CMD", "DELTA", "END", "FIRST", "HEADER", "HELLO", "JUMP", "KINDS",
    "MAGIC", "MEMORY", "RESEND", "SENSE", "VERSION", "Command", "DeltaNews", "Header", "Memory",
    "MessageError", "News", "Sample", "Sense", "decode_cmd", "decode_delta", "decode_hello",
    "decode_memory", "decode_news", "decode_sense", "encode_cmd", "encode_delta", "encode_end",
    "encode_hello", "encode_memory", "encode_news", "encode_sense", "header",
]  # fmt: skip
