"""Shared fixtures: real SUMO networks from sumo_net/ and a running env closed after use."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from drl_safety.world.road import Road, load_road
from drl_safety.world.road_networks import NET_DIR


@pytest.fixture(scope="session")
def net_dir() -> Path:
    return NET_DIR


@pytest.fixture(scope="session")
def straight_road() -> Road:
    """3 lanes of 3.2 m along +x from (0, 0) to (1000, 0), centred on y = 0."""
    return load_road(NET_DIR / "straight_3lane.net.xml")


@pytest.fixture(scope="session")
def circle_road() -> Road:
    """2 lanes, carriageway centre radius 100 m around (0, 0), counter-clockwise."""
    return load_road(NET_DIR / "circle.net.xml")


@pytest.fixture()
def env_factory() -> Iterator:
    """Build envs that are closed at the end of the test, whatever happens."""
    from drl_safety.env.driving_env import SumoDrivingEnv

    made: list[SumoDrivingEnv] = []

    def make(*args, **kwargs) -> SumoDrivingEnv:
        env = SumoDrivingEnv(*args, **kwargs)
        made.append(env)
        return env

    yield make
    for env in made:
        env.close()


@pytest.fixture()
def tiny_sumo_train_config(tmp_path: Path) -> Path:
    """A --config for a few hundred training steps on the real SUMO env (small nets, short
    episodes)."""
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        "[ddpg]\nactor_hidden = [32]\ncritic_hidden = [32, 32]\nlearning_starts = 50\n"
        "batch_size = 16\nbuffer_size = 1000\n[env]\nmax_steps = 100\n"
    )
    return cfg
