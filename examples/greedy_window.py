"""A hand-written stand-in for a trained model, to try the `learned` policy without torch.

    anisocov run paper --set policy.name=learned \
        --set policy.learned.model=greedy_window:act --trust-code    # with examples/ on the path

`act(obs)` takes one agent's observation dict (docs/rl.md: `map` (2, W, W), channel 0 the
deficit max(C* - Q, 0) at window cell (a, b), row b + half, column a + half, a along the
heading, b to the left) and returns (u [m/s], omega [rad/s]): head for the
deficit-weighted centroid of its window (the cells more than 2 window cells away), turning at
omega = 2 bearing and driving at u = 2 max(cos(bearing), 0.25) m/s. The `learned`
policy clips the result to the env's action box and the loop applies the guard.
"""

from __future__ import annotations

import math

import numpy as np

SPEED = 2.0  # [m/s]
TURN_GAIN = 2.0  # [1/s]


def act(obs: dict[str, np.ndarray]) -> np.ndarray:
    """(2,) [u, omega] toward the deficit of the agent's window (module docstring)."""
    deficit = np.asarray(obs["map"][0], dtype=float)
    half = deficit.shape[0] // 2
    b, a = np.mgrid[-half : half + 1, -half : half + 1]
    weight = deficit * (np.hypot(a, b) > 2)  # not the cells the camera is already on
    total = weight.sum()
    if total <= 0.0:  # nothing left to cover in view: turn on the spot to look elsewhere
        return np.array([0.0, TURN_GAIN])
    bearing = math.atan2(float((weight * b).sum()), float((weight * a).sum()))
    return np.array([SPEED * max(math.cos(bearing), 0.25), TURN_GAIN * bearing])
