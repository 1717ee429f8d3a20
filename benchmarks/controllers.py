"""Time one ``act`` call of the numpy controllers [µs]; the APF target is < 10 µs.

Run: ``python benchmarks/controllers.py``. Blends use a constant learning part, so their figures
exclude the DDPG network's forward pass.
"""

from __future__ import annotations

import timeit

import numpy as np

from drl_safety.controllers import (
    AdaptiveBlend,
    ApfController,
    Blend,
    ConstantController,
    Controller,
    TrackingController,
)

N_CALLS = 20_000


def observation(crowded: bool) -> dict[str, np.ndarray]:
    """An observation with all 36 sectors empty, or with four opponents."""
    opponents = np.full(36, 200.0, dtype=np.float32)
    if crowded:
        opponents[[8, 18, 27, 35]] = [12.0, 25.0, 6.0, 40.0]
    return {
        "opponents": opponents,
        "laneHeadingError": np.array([0.02], dtype=np.float32),
        "laneOffset": np.array([0.4], dtype=np.float32),
        "speedX": np.array([22.0], dtype=np.float32),
        "speedLimit": np.array([25.0], dtype=np.float32),
    }


def micros_per_act(ctrl: Controller, obs: dict[str, np.ndarray]) -> float:
    """Best-of-5 mean time of ``ctrl.act(obs)`` [µs]."""
    runs = timeit.repeat(lambda: ctrl.act(obs), number=N_CALLS, repeat=5)
    return min(runs) / N_CALLS * 1e6


def main() -> None:
    """Print µs per act for each controller, without and with opponents."""
    learning = ConstantController(0.1, 0.5)
    controllers: list[Controller] = [
        ApfController(),
        TrackingController(),
        Blend(learning),
        AdaptiveBlend(learning),
    ]
    print(f"{'controller':<12} {'empty [µs]':>11} {'4 opp. [µs]':>12}")
    for ctrl in controllers:
        empty = micros_per_act(ctrl, observation(crowded=False))
        crowded = micros_per_act(ctrl, observation(crowded=True))
        print(f"{ctrl.name:<12} {empty:>11.2f} {crowded:>12.2f}")


if __name__ == "__main__":
    main()
