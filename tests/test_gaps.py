"""Footprint gaps and TTC (drl_safety.env.gaps): hand-computed answers, and the plain-float
path for a few vehicles equal to the array path bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drl_safety.env import gaps as gaps_mod
from drl_safety.env.gaps import FEW_VEHICLES, parallel_gaps

EGO = (10.0, 5.0, 0.0, 20.0, 4.0, 2.0)  # at (10, 5) heading +x at 20 m/s, 4 m x 2 m


def _cols(rows: list[tuple[float, ...]]) -> tuple[np.ndarray, ...]:
    a = np.array(rows, dtype=float).reshape(-1, 6)
    return a[:, :2].copy(), a[:, 2].copy(), a[:, 3].copy(), a[:, 4].copy(), a[:, 5].copy()


def test_a_leader_ahead_and_a_car_beside() -> None:
    # leader 30 m ahead at 10 m/s (4.5 m long): gap 30 - 2 - 2.25; TTC gap / 10 m/s closing
    # beside: 4 m to the left, parallel, same speed: lateral gap 4 - 1 - 1, no closing
    gaps, ttc = parallel_gaps(EGO, *_cols([(40, 5, 0, 10, 4.5, 2), (10, 9, 0, 20, 4, 2)]))
    assert gaps.tolist() == pytest.approx([25.75, 2.0])
    assert ttc == pytest.approx(25.75 / 10.0)


def test_a_car_behind_closing_in_and_one_opposite_not_in_the_path() -> None:
    # behind, 20 m back at 25 m/s: closes at 5 m/s; opposite lane (4 m right) oncoming
    gaps, ttc = parallel_gaps(EGO, *_cols([(-10, 5, 0, 25, 4, 2), (60, 1, math.pi, 15, 4, 2)]))
    assert gaps[0] == pytest.approx(16.0)
    assert gaps[1] == pytest.approx(math.hypot(46.0, 2.0))
    assert ttc == pytest.approx(16.0 / 5.0)
    far, none = parallel_gaps(EGO, *_cols([(60, 1, math.pi, 15, 4, 2)]))
    assert none == math.inf and far[0] > 0


@pytest.mark.parametrize("n", [1, 5, FEW_VEHICLES])
def test_few_vehicles_give_the_array_paths_values_bit_for_bit(n: int) -> None:
    rng = np.random.default_rng(n)
    for _ in range(50):
        rows = [
            (
                *rng.uniform(-60, 60, 2),
                rng.uniform(-4, 4),
                rng.uniform(0, 30),
                rng.uniform(3, 12),
                rng.uniform(1.5, 2.6),
            )
            for _ in range(n)
        ]
        ego = (*rng.uniform(-5, 5, 2), rng.uniform(-4, 4), rng.uniform(0, 30), 4.5, 1.9)
        few = parallel_gaps(ego, *_cols(rows))
        many = gaps_mod._gaps_arrays(ego, *_cols(rows))
        np.testing.assert_array_equal(few[0], many[0])
        assert few[1] == many[1]
