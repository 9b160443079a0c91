"""The network model (world/network.py, issue 29): `deliver` is pure and follows its laws
(Bernoulli loss, exponential delay, a hard range), the delta codec round-trips and refuses what
is not a message, and the `[network]` section validates."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from anisocov.config.loading import load_scenario
from anisocov.config.sections import ScenarioError
from anisocov.world.network import (
    HEADER_BYTES,
    NetworkSpec,
    decode_delta,
    deliver,
    delta_size,
    encode_delta,
    link,
)

M = 4000  # messages per statistical check


def test_deliver_is_pure_and_order_free():
    spec = NetworkSpec(delay=0.2, loss=0.3, range=5.0)
    args = [(7, s, r, q, 0.05 * q, 1.0 + r) for s in range(3) for r in range(3) for q in range(20)]
    forward = [deliver(*a, spec) for a in args]
    backward = [deliver(*a, spec) for a in reversed(args)][::-1]
    assert forward == backward
    assert forward == [link(spec)(*a) for a in args]
    # another seed decides differently (not a constant)
    assert forward != [deliver(8, *a[1:], spec) for a in args]


def test_perfect_link_and_total_loss():
    assert deliver(0, 0, 1, 5, 1.25, 100.0, NetworkSpec()) == 1.25
    assert all(deliver(0, 0, 1, q, 1.0, 0.0, NetworkSpec(loss=1.0)) is None for q in range(M))


def test_loss_is_bernoulli():
    """The lost fraction is within 4 binomial standard deviations of `loss`, and the losses of
    consecutive messages are uncorrelated (a lag-1 correlation within 4/sqrt(M) of 0)."""
    p = 0.3
    lost = np.array([deliver(3, 1, 2, q, 0.0, 0.0, NetworkSpec(loss=p)) is None for q in range(M)])
    assert abs(lost.mean() - p) < 4 * math.sqrt(p * (1 - p) / M)
    x = lost.astype(float) - lost.mean()
    assert abs(np.dot(x[:-1], x[1:]) / np.dot(x, x)) < 4 / math.sqrt(M)


def test_delay_is_exponential_with_the_mean():
    """Kolmogorov-Smirnov against Exp(mean 0.2): the seeded sample is not rejected at 1 %, and
    the sample mean is within 4 sigma/sqrt(M) (sigma = the mean for an exponential)."""
    mean = 0.2
    spec = NetworkSpec(delay=mean)
    d = np.array([deliver(5, 0, 3, q, 10.0, 1.0, spec) for q in range(M)]) - 10.0
    assert d.min() >= 0
    assert abs(d.mean() - mean) < 4 * mean / math.sqrt(M)
    assert stats.kstest(d, "expon", args=(0, mean)).pvalue > 0.01


def test_range_is_hard_and_independent_of_loss():
    spec = NetworkSpec(range=6.0, loss=0.5)
    free = NetworkSpec(loss=0.5)
    for q in range(200):
        inside = deliver(1, 0, 1, q, 2.0, 6.0, spec)  # at the range: heard (<=)
        assert inside == deliver(1, 0, 1, q, 2.0, 6.0, free)  # the same draw as unlimited
        assert deliver(1, 0, 1, q, 2.0, math.nextafter(6.0, 7.0), spec) is None
    assert deliver(0, 0, 1, 0, 0.0, 1e-9, NetworkSpec(range=0.0)) is None


@pytest.mark.parametrize("k", [0, 1, 37])
def test_codec_round_trips_bit_for_bit(k):
    rng = np.random.default_rng(k)
    idx = rng.integers(0, 2**31 - 1, k).astype(np.int32)
    val = rng.standard_normal(k) * 10.0 ** rng.integers(-300, 300, k)
    data = encode_delta(idx, val, sender=3, seq=2**32 - 1, t=12.35)
    assert len(data) == delta_size(k) == 24 + 12 * k
    out = decode_delta(data)
    assert (out.sender, out.seq, out.t) == (3, 2**32 - 1, 12.35)
    assert out.indices.dtype == np.int32 and np.array_equal(out.indices, idx)
    assert out.values.tobytes() == val.astype(np.float64).tobytes()


def test_codec_refuses_what_is_not_a_message():
    good = encode_delta(np.array([4], dtype=np.int32), np.array([0.5]), 1, 2, 0.1)
    with pytest.raises(ValueError, match="at least 24 bytes"):
        decode_delta(good[:10])
    with pytest.raises(ValueError, match="magic"):
        decode_delta(b"XX" + good[2:])
    with pytest.raises(ValueError, match="version"):
        decode_delta(good[:2] + b"\x09" + good[3:])
    with pytest.raises(ValueError, match="has 36 bytes, got 35"):
        decode_delta(good[:-1])
    bad_idx = good[:HEADER_BYTES] + np.array([-1], "<i4").tobytes() + good[HEADER_BYTES + 4 :]
    with pytest.raises(ValueError, match="negative"):
        decode_delta(bad_idx)
    with pytest.raises(ValueError, match="finite"):
        encode_delta(np.array([1], dtype=np.int32), np.array([np.nan]))
    with pytest.raises(ValueError, match="shapes"):
        encode_delta(np.array([1, 2], dtype=np.int32), np.array([1.0]))


def test_network_section():
    assert NetworkSpec.from_scenario(load_scenario("paper")) is None
    spec = NetworkSpec.from_scenario(load_scenario("paper", ["network.period=0.5"]))
    assert spec == NetworkSpec(range=None, delay=0.0, loss=0.0, period=0.5, period_steps=10)
    # an absent section writes no [network] table: a result's scenario text is as before
    assert "[network]" not in load_scenario("paper").to_toml()
    assert "[network]" in load_scenario("paper", ["network.loss=0.1"]).to_toml()


@pytest.mark.parametrize(
    ("setting", "message"),
    [
        ("network.period=0.07", r"network.period = 0.07 must be a whole number .* 0.05 or 0.1"),
        ("network.period=0.01", r"at least 1\) of steps .* use e.g. 0.05$"),
        ("network.loss=1.5", "network.loss"),
        ("network.range=-1", "network.range"),
        ("network.delay=-0.1", "network.delay"),
        ("network.rnage=3", "rnage"),
    ],
)
def test_network_section_refuses(setting, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario("paper", [setting])
