"""The network that carries the agents' coverage memory (issue 29, docs/network.md): which
message reaches which agent and when (`deliver`), and the bytes of a message (`encode_delta`,
`decode_delta`, `delta_size`).

The model, per message (sender j, its number `seq`, sent at t_send) and per receiver i != j:

- **range**: i hears it only if |p_i - p_j| <= range at t_send (unset: always);
- **loss**: Bernoulli, lost with probability `loss`, independently per message and receiver;
- **delay**: exponential with mean `delay`, t_arrive = t_send + delay * E, E ~ Exp(1). The
  exponential is the one-parameter law of a queue's waiting time under random load (the mean
  is the one number a user knows), it has no upper bound (a late message stays possible), and
  it reorders messages; a delta of Q is additive, so a reordered delta costs nothing but the
  rounding of a sum. delay = 0 gives t_send exactly.

`deliver` is a pure function of its arguments: its two uniforms are the Philox counter-based
generator's output (numpy.random.Philox, Salmon et al. 2011) for the key (seed, NETWORK_STREAM)
and the counter (sender, receiver, seq, 0), so every process decides every link by itself,
in any order, and a run does not depend on the order messages arrive in. The loss and the delay
are drawn whether or not the receiver is in range, so the conditions of one seed differ only
in what they change (common random numbers).

A message is the sparse delta of the sender's coverage since its previous message: the cells
its footprint changed (int32 flat indices, row-major over the grid) and the amounts added
(float64, so that what arrives sums to exactly what was deposited). Its layout, little-endian,
plain numbers only (nothing in it can run code):

    offset  size  field
    0       2     magic b"QD"
    2       1     version (1)
    3       1     reserved (0)
    4       4     sender (uint32)
    8       4     seq (uint32): the sender's message number
    12      8     t (float64): the simulated time it was sent [s]
    20      4     k (uint32): number of cells
    24      4k    indices (int32, >= 0)
    24+4k   8k    values (float64, finite)

so a message of k cells is `delta_size(k)` = 24 + 12 k bytes.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from functools import partial
from typing import Protocol

import numpy as np

from ..config.scenario import Scenario

NETWORK_STREAM = 0x6E6574_29
"""The second word of the Philox key: the network's stream, apart from every other use of the
seed (the policies' generators are seeded [seed, 1], the pose noise [seed, 2])."""

_HEADER = struct.Struct("<2sBBIIdI")
MAGIC = b"QD"
VERSION = 1
HEADER_BYTES = _HEADER.size
"""Bytes of a message's header (24)."""

_UNIT = 2.0**-53


@dataclass(frozen=True, slots=True)
class NetworkSpec:
    """A network with its keys resolved (`from_scenario`): range [m] (None: unlimited), delay
    [s] (mean), loss (probability per message and receiver), period [s] and period_steps
    (the period in steps of dt, >= 1)."""

    range: float | None = None
    delay: float = 0.0
    loss: float = 0.0
    period: float = 0.05
    period_steps: int = 1

    def __post_init__(self) -> None:
        checks = (
            ("range", self.range is None or (math.isfinite(self.range) and self.range >= 0),
             "a distance >= 0 [m] or None (unlimited)"),
            ("delay", math.isfinite(self.delay) and self.delay >= 0, "a mean delay >= 0 [s]"),
            ("loss", 0 <= self.loss <= 1, "a probability in [0, 1]"),
            ("period", math.isfinite(self.period) and self.period > 0, "a time > 0 [s]"),
            ("period_steps", self.period_steps >= 1, "a whole number of steps >= 1"),
        )  # fmt: skip
        for name, ok, allowed in checks:
            if not ok:
                raise ValueError(f"network {name} = {getattr(self, name)!r}: must be {allowed}")

    @classmethod
    def from_scenario(cls, scn: Scenario) -> NetworkSpec | None:
        """The scenario's `[network]`, resolved (unset keys: a perfect link, a message every
        step); None when the section is absent (no key set): no network is modelled."""
        net, dt = scn.network, scn.simulation.dt
        if not net.active:
            return None
        steps = 1 if net.period is None else max(1, round(net.period / dt))
        return cls(
            range=net.range,
            delay=0.0 if net.delay is None else net.delay,
            loss=0.0 if net.loss is None else net.loss,
            period=steps * dt,
            period_steps=steps,
        )


def _uniforms(seed: int, sender: int, receiver: int, seq: int) -> tuple[float, float]:
    """Two uniforms in [0, 1) from Philox at key (seed, NETWORK_STREAM), counter (sender,
    receiver, seq, 0): the top 53 bits of each 64-bit output."""
    bits = np.random.Philox(
        key=np.array([seed, NETWORK_STREAM], dtype=np.uint64),
        counter=np.array([sender, receiver, seq, 0], dtype=np.uint64),
    ).random_raw(2)
    return int(bits[0] >> 11) * _UNIT, int(bits[1] >> 11) * _UNIT


def deliver(
    seed: int,
    sender: int,
    receiver: int,
    seq: int,
    t_send: float,
    distance: float,
    spec: NetworkSpec,
) -> float | None:
    """The simulated time [s] at which message `seq` of `sender`, sent at t_send, reaches
    `receiver` at `distance` [m] from it (at t_send), or None: lost, or out of range.

    Pure: the same arguments give the same answer in any process, in any order (module doc).
    seed, sender, receiver, seq: integers in [0, 2**64).
    """
    u_loss, u_delay = _uniforms(seed, sender, receiver, seq)
    if spec.range is not None and not distance <= spec.range:
        return None
    if u_loss < spec.loss:  # u in [0, 1): loss 0 never, loss 1 always
        return None
    if spec.delay == 0.0:
        return t_send
    return t_send + spec.delay * -math.log1p(-u_delay)  # inverse CDF of Exp(1), u in [0, 1)


class Link(Protocol):
    """A network as the processes see it: deliver(seed, sender, receiver, seq, t_send,
    distance) -> arrival time or None (`link`)."""

    def __call__(
        self, seed: int, sender: int, receiver: int, seq: int, t_send: float, distance: float
    ) -> float | None: ...


def link(spec: NetworkSpec) -> Link:
    """`deliver` with `spec` bound: the six-argument callable a process is given."""
    return partial(deliver, spec=spec)


def perfect_link(
    seed: int, sender: int, receiver: int, seq: int, t_send: float, distance: float
) -> float | None:
    """Every message arrives when it is sent (lock-step)."""
    return t_send


# ---------------------------------------------------------------------------- the codec


@dataclass(frozen=True, slots=True)
class Delta:
    """A decoded message: sender, seq, t [s], indices (k,) int32, values (k,) float64."""

    sender: int
    seq: int
    t: float
    indices: np.ndarray
    values: np.ndarray


def delta_size(k: int) -> int:
    """Bytes of a message of k cells: the 24-byte header, 4 k of indices, 8 k of values."""
    if k < 0:
        raise ValueError(f"a message has k >= 0 cells, got {k}")
    return HEADER_BYTES + 12 * k


def encode_delta(
    indices: np.ndarray, values: np.ndarray, sender: int = 0, seq: int = 0, t: float = 0.0
) -> bytes:
    """The message of a delta: indices (k,) flat cells (int32, >= 0), values (k,) the amounts
    added there (float64, finite); the header says who sent it, its number and when (module
    doc's layout)."""
    idx = np.asarray(indices)
    val = np.asarray(values)
    if idx.ndim != 1 or val.ndim != 1 or idx.shape != val.shape:
        raise ValueError(
            f"a delta is indices (k,) and values (k,), got shapes {idx.shape} and {val.shape}"
        )
    if idx.size and (idx.min() < 0 or idx.max() > np.iinfo(np.int32).max):
        raise ValueError("delta indices must be flat cell numbers in [0, 2**31)")
    if not np.all(np.isfinite(val)):
        raise ValueError("delta values must be finite")
    for name, v in (("sender", sender), ("seq", seq)):
        if not 0 <= v < 2**32:
            raise ValueError(f"delta {name} = {v} must be in [0, 2**32)")
    head = _HEADER.pack(MAGIC, VERSION, 0, sender, seq, float(t), idx.size)
    return (
        head
        + np.ascontiguousarray(idx, dtype="<i4").tobytes()
        + np.ascontiguousarray(val, dtype="<f8").tobytes()
    )


def decode_delta(data: bytes) -> Delta:
    """The delta of a message (`encode_delta`); ValueError naming what is wrong with bytes that
    are not one (wrong magic, version or length, a negative index, a value not finite)."""
    if len(data) < HEADER_BYTES:
        raise ValueError(f"a delta message has at least {HEADER_BYTES} bytes, got {len(data)}")
    magic, version, _, sender, seq, t, k = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ValueError(f"not a delta message: magic {magic!r}, expected {MAGIC!r}")
    if version != VERSION:
        raise ValueError(f"delta message version {version}; this anisocov reads {VERSION}")
    if len(data) != delta_size(k):
        raise ValueError(f"a delta message of {k} cells has {delta_size(k)} bytes, got {len(data)}")
    idx = np.frombuffer(data, dtype="<i4", count=k, offset=HEADER_BYTES).astype(np.int32)
    val = np.frombuffer(data, dtype="<f8", count=k, offset=HEADER_BYTES + 4 * k).astype(np.float64)
    if k and idx.min() < 0:
        raise ValueError("a delta message has a negative cell index")
    if not np.all(np.isfinite(val)):
        raise ValueError("a delta message has a value that is not finite")
    return Delta(int(sender), int(seq), float(t), idx, val)


__all__ = [
    "HEADER_BYTES",
    "MAGIC",
    "NETWORK_STREAM",
    "VERSION",
    "Delta",
    "Link",
    "NetworkSpec",
    "decode_delta",
    "deliver",
    "delta_size",
    "encode_delta",
    "link",
    "perfect_link",
]  # fmt: skip
