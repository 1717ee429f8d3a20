"""`python -m drl_safety.train` on cheap gymnasium envs: outputs, resume, Ctrl-C, errors."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

from drl_safety.agents import load_agent
from drl_safety.controllers.ddpg_policy import DDPGPolicy
from drl_safety.errors import CheckpointError, ConfigError
from drl_safety.experiments.training import CSV_COLUMNS, main

SMALL_TOML = """
[ddpg]
actor_hidden = [32, 32]
critic_hidden = [32, 32]
learning_starts = 50
batch_size = 32
buffer_size = 5000
"""
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


class NanRewardEnv(gym.Env[np.ndarray, np.ndarray]):
    """Box env whose reward turns NaN after 120 steps (to make the critic diverge)."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

    def __init__(self) -> None:
        self.t = 0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        return np.zeros(3, np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.t += 1
        reward = float("nan") if self.t > 120 else 1.0
        return np.zeros(3, np.float32), reward, False, False, {}


def _make_nan_env(**kwargs: Any) -> NanRewardEnv:
    return NanRewardEnv()


if "drl_safety_test/NanReward-v0" not in gym.registry:
    gym.register("drl_safety_test/NanReward-v0", entry_point=_make_nan_env, max_episode_steps=50)


@pytest.fixture()
def small_config(tmp_path: Path) -> Path:
    path = tmp_path / "small.toml"
    path.write_text(SMALL_TOML)
    return path


def run(
    out: Path, config: Path | None, *extra: str, steps: int = 400, env_id: str = "Pendulum-v1"
) -> int:
    args = ["--env-id", env_id, "--steps", str(steps), "--out", str(out), "--no-progress", *extra]
    if config is not None:
        args += ["--config", str(config)]
    return main(args)


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def test_train_writes_log_plots_checkpoint_and_policy(tmp_path: Path, small_config: Path) -> None:
    out = tmp_path / "run"
    assert run(out, small_config, "--checkpoint-every", "200", "--eval-every", "200") == 0
    rows = read_csv(out / "episodes.csv")
    assert list(rows[0].keys()) == list(CSV_COLUMNS)
    assert [int(r["step"]) for r in rows] == [200, 400]  # Pendulum: 200-step episodes
    assert [int(r["length"]) for r in rows] == [200, 200]
    assert all(np.isfinite(float(r[k])) for r in rows for k in ("return", "avg_q", "critic_loss"))
    assert float(rows[1]["wall_s"]) > float(rows[0]["wall_s"]) > 0
    assert len(read_csv(out / "eval.csv")) == 2
    for name in ("return.png", "avg_q.png"):
        assert (out / name).read_bytes()[:8] == PNG_MAGIC
    agent, extra = load_agent(out / "checkpoint.pt")
    assert agent.env_steps == 400 and agent.updates == 400 - 50 + 1
    assert extra["trainer"]["episode"] == 2
    assert (out / "run.json").is_file()
    policy = DDPGPolicy.load(out / "policy")
    obs = np.array([1.0, 0.0, 0.5], np.float32)
    with torch.no_grad():
        expected = agent.actor(torch.as_tensor(obs[None]))[0].numpy()
    assert np.allclose(policy.act(obs), expected, atol=1e-6)
    assert policy.spec["training"]["env_steps"] == 400
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temp files left


def test_resume_continues_exactly(tmp_path: Path, small_config: Path) -> None:
    whole, split = tmp_path / "whole", tmp_path / "split"
    assert run(whole, small_config, "--save-buffer", "--checkpoint-every", "200") == 0
    assert run(split, small_config, "--save-buffer", steps=200) == 0
    assert load_agent(split / "checkpoint.pt")[0].env_steps == 200
    assert main(["--out", str(split), "--steps", "400", "--resume", "--no-progress"]) == 0

    def strip(rows: list[dict[str, str]]) -> list[dict[str, str]]:
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]

    assert strip(read_csv(split / "episodes.csv")) == strip(read_csv(whole / "episodes.csv"))
    a, b = load_agent(whole / "checkpoint.pt")[0], load_agent(split / "checkpoint.pt")[0]
    assert (a.env_steps, a.updates) == (b.env_steps, b.updates)
    for x, y in zip(a.actor.state_dict().values(), b.actor.state_dict().values(), strict=True):
        assert torch.equal(x, y)


def test_resume_drops_rows_logged_after_the_checkpoint(tmp_path: Path, small_config: Path) -> None:
    out = tmp_path / "run"
    assert run(out, small_config, steps=200) == 0
    with (out / "episodes.csv").open("a") as fh:  # as if the run had logged on, then crashed
        fh.write("300,2,-1.0,100,nan,0.0,0.0,0.0,9.0\n")
    assert main(["--out", str(out), "--steps", "400", "--resume", "--no-progress"]) == 0
    rows = read_csv(out / "episodes.csv")
    assert [(r["step"], r["episode"]) for r in rows] == [("200", "1"), ("400", "2")]


def test_corrupt_checkpoint_and_bad_arguments(tmp_path: Path, small_config: Path) -> None:
    out = tmp_path / "run"
    assert run(out, small_config, steps=60) == 0
    with pytest.raises(ConfigError, match="already holds a checkpoint"):
        run(out, small_config, steps=60)
    with pytest.raises(ConfigError, match="--seed"):
        main(["--out", str(out), "--resume", "--seed", "5", "--no-progress"])
    (out / "checkpoint.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match=r"checkpoint\.pt"):
        main(["--out", str(out), "--steps", "100", "--resume", "--no-progress"])
    with pytest.raises(CheckpointError, match="does not exist"):
        main(["--out", str(tmp_path / "nothing"), "--resume", "--no-progress"])
    bad = tmp_path / "bad.toml"
    bad.write_text("[ddpg]\nlearning_rate = 0.1\n")
    with pytest.raises(ConfigError, match="learning_rate"):
        run(tmp_path / "other", bad)
    bad.write_text("[trainer]\nx = 1\n")
    with pytest.raises(ConfigError, match="unknown table"):
        run(tmp_path / "other", bad)


def test_divergence_exits_1_and_keeps_the_last_good_checkpoint(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        "[ddpg]\nactor_hidden = [8]\ncritic_hidden = [8, 8]\nlearning_starts = 10\n"
        "batch_size = 8\nbuffer_size = 1000\n"
    )
    out = tmp_path / "run"
    status = run(
        out, cfg, "--checkpoint-every", "100", steps=1000, env_id="drl_safety_test/NanReward-v0"
    )
    assert status == 1
    agent, _ = load_agent(out / "checkpoint.pt")
    assert agent.env_steps == 100
    assert all(torch.isfinite(p).all() for p in agent.critic.parameters())


def test_sigint_saves_a_checkpoint_and_resume_finishes(tmp_path: Path, small_config: Path) -> None:
    out = tmp_path / "run"
    cmd = [
        sys.executable,
        "-m",
        "drl_safety.train",
        "--env-id",
        "Pendulum-v1",
        "--steps",
        "1000000",
        "--out",
        str(out),
        "--config",
        str(small_config),
        "--no-progress",
        "--checkpoint-every",
        "0",
    ]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        deadline = time.monotonic() + 60
        log = out / "episodes.csv"
        while time.monotonic() < deadline and not (log.is_file() and len(read_csv(log)) >= 1):
            assert proc.poll() is None, proc.communicate()[0]
            time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        output, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, output
    assert b"interrupted at step" in output and b"Traceback" not in output
    agent, _ = load_agent(out / "checkpoint.pt")
    assert agent.env_steps >= 200
    steps = agent.env_steps + 30
    assert main(["--out", str(out), "--steps", str(steps), "--resume", "--no-progress"]) == 0
    assert load_agent(out / "checkpoint.pt")[0].env_steps == steps
    episodes = [int(r["episode"]) for r in read_csv(out / "episodes.csv")]
    assert episodes == list(range(1, len(episodes) + 1))


@pytest.mark.sumo
def test_sumo_env_smoke(tmp_path: Path, tiny_sumo_train_config: Path) -> None:
    """A few hundred steps on the real SUMO env (skipped where SUMO cannot start)."""
    pytest.importorskip("libsumo")
    cfg = tiny_sumo_train_config
    out = tmp_path / "run"
    assert (
        main(
            [
                "--net",
                "straight_1lane",
                "--steps",
                "450",
                "--out",
                str(out),
                "--config",
                str(cfg),
                "--eval-every",
                "100",
                "--export",
                str(tmp_path / "exported"),
                "--obs-preset",
                "paper",
                "--no-progress",
            ]
        )
        == 0
    )
    # fixed-start evaluations: the best one is kept and is what --export copies
    evals = read_csv(out / "eval.csv")
    assert len(evals) >= 2
    best = max(float(r["distance_m"]) for r in evals)
    meta = DDPGPolicy.load(out / "best_policy").spec["training"]
    assert meta["eval_distance_m"] == pytest.approx(best)
    assert (tmp_path / "exported" / "actor.safetensors").read_bytes() == (
        out / "best_policy" / "actor.safetensors"
    ).read_bytes()
    policy = DDPGPolicy.load(out / "policy")
    assert policy.obs_keys == (
        "focus",
        "track",
        "speedX",
        "speedY",
        "rpm",
        "wheelSpinVel",
        "trackPos",
        "angle",
    )
    assert policy.spec["obs_normalisation"]["applied_by"] == "drl_safety.env.sensors.flatten"
    rows = read_csv(out / "episodes.csv")
    assert rows and all(np.isfinite(float(r["distance_m"])) for r in rows)
