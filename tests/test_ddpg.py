"""DDPG agent: config, networks, buffer, noise, update, learning,
determinism, checkpoints and the exported policy (DDPGPolicy)."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from drl_safety.agents import (
    ActionNoise,
    DDPGAgent,
    DDPGConfig,
    LinearSchedule,
    ReplayBatch,
    ReplayBuffer,
    TrainingDivergedError,
    export_policy,
    load_agent,
    read_checkpoint,
    save_checkpoint,
)
from drl_safety.agents.checkpoint import CHECKPOINT_FORMAT
from drl_safety.controllers.ddpg_policy import DDPGPolicy, read_safetensors
from drl_safety.errors import CheckpointError, ConfigError, DrlSafetyError

SMALL = {
    "actor_hidden": [16, 12],
    "critic_hidden": [16, 12],
    "batch_size": 8,
    "buffer_size": 200,
    "learning_starts": 8,
}


def small_agent(seed: int = 0, obs_dim: int = 5, **changes) -> DDPGAgent:
    return DDPGAgent(obs_dim, 2, DDPGConfig.from_dict({**SMALL, **changes}), seed=seed)


def random_batch(
    rng: np.random.Generator, n: int, obs_dim: int, p_term: float = 0.3
) -> ReplayBatch:
    return ReplayBatch(
        obs=rng.standard_normal((n, obs_dim)).astype(np.float32),
        actions=rng.uniform(-1, 1, (n, 2)).astype(np.float32),
        rewards=rng.standard_normal((n, 1)).astype(np.float32),
        next_obs=rng.standard_normal((n, obs_dim)).astype(np.float32),
        terminated=(rng.random((n, 1)) < p_term).astype(np.float32),
    )


def fill(agent: DDPGAgent, n: int, seed: int = 0) -> None:
    b = random_batch(np.random.default_rng(seed), n, agent.obs_dim)
    agent.buffer.extend(b.obs, b.actions, b.rewards[:, 0], b.next_obs, b.terminated[:, 0])


def all_params(agent: DDPGAgent) -> list[torch.Tensor]:
    nets = (agent.actor, agent.critic, agent.actor_target, agent.critic_target)
    return [p.detach().clone() for net in nets for p in net.parameters()]


# ----------------------------------------------------------------------------- config
def test_config_defaults_follow_the_paper_and_lillicrap() -> None:
    c = DDPGConfig()
    assert (c.actor_hidden, c.critic_hidden) == ((400, 300), (400, 300))
    assert c.critic_action_layer == 1  # the action enters the critic's second layer
    assert (c.actor_lr, c.critic_lr, c.gamma, c.batch_size, c.tau) == (1e-4, 1e-3, 0.99, 64, 1e-3)
    assert (c.noise_type, c.noise_theta, c.noise_sigma, c.noise_mean) == ("ou", 0.15, 0.2, 0.0)
    assert c.final_init == 3e-3
    import dataclasses

    assert all(f.metadata.get("help") for f in dataclasses.fields(DDPGConfig))


@pytest.mark.parametrize(
    ("data", "key"),
    [
        ({"not_a_field": 1}, "not_a_field"),
        ({"batch_size": 1.5}, "batch_size"),
        ({"batch_size": True}, "batch_size"),
        ({"gamma": math.nan}, "gamma"),
        ({"actor_lr": math.inf}, "actor_lr"),
        ({"gamma": 1.5}, "gamma"),
        ({"noise_type": "pink"}, "noise_type"),
        ({"actor_hidden": []}, "actor_hidden"),
        ({"critic_action_layer": 2}, "critic_action_layer"),
        ({"noise_sigma": [0.1, "x"]}, "noise_sigma"),
        ({"buffer_size": 10, "batch_size": 64}, "buffer_size"),
    ],
)
def test_config_rejects_bad_values(data: dict, key: str) -> None:
    with pytest.raises(ConfigError) as err:
        DDPGConfig.from_dict(data, "run.toml")
    assert err.value.source == "run.toml"
    assert err.value.key_path == key
    assert "run.toml" in str(err.value) and key in str(err.value)


def test_config_from_toml_and_per_action_noise(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text("[ddpg]\nnoise_mean = [0.0, 0.3]\nbatch_size = 32\nactor_hidden = [64, 64]\n")
    c = DDPGConfig.load_toml(path, "ddpg")
    assert c.noise_mean == (0.0, 0.3) and c.batch_size == 32 and c.actor_hidden == (64, 64)
    assert DDPGConfig.from_dict(c.to_dict()) == c
    assert c.replace(noise_sigma=[0.1, 0.2]).noise_sigma == (0.1, 0.2)
    path.write_text("[ddpg]\nnoise_theta = [0.5, -1.0]\n")
    with pytest.raises(ConfigError) as err:
        DDPGConfig.load_toml(path, "ddpg")
    assert err.value.source == str(path) and err.value.key_path.startswith("ddpg.noise_theta")
    assert str(path) in str(err.value) and "-1.0" in str(err.value)
    path.write_text("[ddpg\n")
    with pytest.raises(ConfigError, match="invalid TOML"):
        DDPGConfig.load_toml(path, "ddpg")
    with pytest.raises(ConfigError, match="per action dim"):
        DDPGAgent(4, 2, DDPGConfig.from_dict({"noise_sigma": [0.1, 0.2, 0.3]}))


# ----------------------------------------------------------------------------- networks
def test_network_shapes_and_lillicrap_init() -> None:
    agent = DDPGAgent(33, 2, DDPGConfig(buffer_size=64), seed=0)
    actor = dict(agent.actor.named_parameters())
    critic = dict(agent.critic.named_parameters())
    assert {k: tuple(v.shape) for k, v in actor.items() if k.endswith("weight")} == {
        "hidden.0.weight": (400, 33),
        "hidden.1.weight": (300, 400),
        "out.weight": (2, 300),
    }
    assert {k: tuple(v.shape) for k, v in critic.items() if k.endswith("weight")} == {
        "hidden.0.weight": (400, 33),
        "hidden.1.weight": (300, 400),
        "action_in.weight": (300, 2),  # the action joins the second layer
        "out.weight": (1, 300),
    }
    for params in (actor, critic):
        assert params["out.weight"].abs().max() <= 3e-3 and params["out.bias"].abs().max() <= 3e-3
    assert actor["hidden.0.weight"].abs().max() <= 1 / math.sqrt(33)
    assert critic["hidden.1.weight"].abs().max() <= 1 / math.sqrt(402)
    assert critic["action_in.weight"].abs().max() <= 1 / math.sqrt(402)
    obs = torch.randn(7, 33)
    mu = agent.actor(obs)
    assert mu.shape == (7, 2) and mu.abs().max() <= 1
    assert agent.critic(obs, mu).shape == (7, 1)
    for online, target in ((agent.actor, agent.actor_target), (agent.critic, agent.critic_target)):
        for p, q in zip(online.parameters(), target.parameters(), strict=True):
            assert torch.equal(p, q)


def test_update_equals_autograd_reference_ddpg() -> None:
    """Our update == textbook DDPG written with autograd and torch.optim.Adam (critic first,
    then the actor against the updated critic, then Polyak averaging)."""
    agent = small_agent(seed=3, tau=0.1, critic_weight_decay=0.01)
    cfg = agent.config
    actor, critic = copy.deepcopy(agent.actor), copy.deepcopy(agent.critic)
    actor_t, critic_t = copy.deepcopy(agent.actor_target), copy.deepcopy(agent.critic_target)
    opt_a = torch.optim.Adam(actor.parameters(), lr=cfg.actor_lr)
    opt_c = torch.optim.Adam(critic.parameters(), lr=cfg.critic_lr, weight_decay=0.01)
    rng = np.random.default_rng(0)
    for _ in range(4):
        batch = random_batch(rng, 8, 5)
        stats = agent.update_on_batch(batch)
        o, a, r, o2, term = (torch.as_tensor(x) for x in batch)
        with torch.no_grad():
            y = r + cfg.gamma * (1 - term) * critic_t(o2, actor_t(o2))
        critic_loss = F.mse_loss(critic(o, a), y)
        opt_c.zero_grad()
        critic_loss.backward()
        opt_c.step()
        actor_loss = -critic(o, actor(o)).mean()
        opt_a.zero_grad()
        actor_loss.backward()
        opt_a.step()
        with torch.no_grad():
            for target_p, online_p in zip(
                [*actor_t.parameters(), *critic_t.parameters()],
                [*actor.parameters(), *critic.parameters()],
                strict=True,
            ):
                target_p.lerp_(online_p, cfg.tau)
        assert stats.critic_loss == pytest.approx(critic_loss.item(), rel=1e-5)
        assert stats.actor_loss == pytest.approx(actor_loss.item(), rel=1e-4, abs=1e-7)
    ours = all_params(agent)
    ref = [p.detach() for net in (actor, critic, actor_t, critic_t) for p in net.parameters()]
    for p, q in zip(ours, ref, strict=True):
        assert torch.allclose(p, q, atol=1e-6)


# ----------------------------------------------------------------------------- buffer
def test_buffer_stores_samples_and_wraps() -> None:
    buf = ReplayBuffer(4, 3, 2, np.random.default_rng(0))
    for i in range(6):
        buf.add(np.full(3, i), np.full(2, -i / 10), float(i), np.full(3, i + 1), terminated=i == 5)
    assert len(buf) == 4 and buf.pos == 2
    assert sorted(buf.rewards[:, 0].tolist()) == [2.0, 3.0, 4.0, 5.0]
    batch = buf.sample(32)
    assert isinstance(batch, ReplayBatch)
    assert batch.obs.dtype == np.float32 and batch.obs.shape == (32, 3)
    assert np.array_equal(batch.next_obs[:, 0], batch.obs[:, 0] + 1)
    assert np.array_equal(batch.terminated[:, 0], (batch.rewards[:, 0] == 5).astype(np.float32))
    out = buf.empty_batch(32)
    assert buf.sample(32, out=out) is out

    state = buf.state_dict()
    assert state["data"]["rewards"][:, 0].tolist() == [4.0, 5.0, 2.0, 3.0]  # storage order
    assert state["pos"] == 2
    other = ReplayBuffer(4, 3, 2, np.random.default_rng(99))
    other.load_state_dict(state)
    assert (len(other), other.pos) == (4, 2)
    assert np.array_equal(other.sample(16).obs, buf.sample(16).obs)  # same data, same generator
    other.add(np.zeros(3), np.zeros(2), 9.0, np.zeros(3), False)
    buf.add(np.zeros(3), np.zeros(2), 9.0, np.zeros(3), False)
    assert np.array_equal(other.rewards, buf.rewards)  # overwrites the same (oldest) slot
    for capacity in (2, 8):  # a full ring only fits a buffer of the same capacity
        with pytest.raises(ValueError, match="capacity"):
            ReplayBuffer(capacity, 3, 2, np.random.default_rng(0)).load_state_dict(state)
    with pytest.raises(ValueError, match="empty"):
        ReplayBuffer(2, 3, 2, np.random.default_rng(0)).sample(1)


def test_observe_stores_termination_not_truncation() -> None:
    agent = small_agent(reward_scale=0.5)
    obs = np.zeros(5, np.float32)
    agent.observe(obs, np.zeros(2, np.float32), 2.0, obs, terminated=False)  # e.g. time limit
    agent.observe(obs, np.zeros(2, np.float32), 4.0, obs, terminated=True)
    assert agent.buffer.terminated[:2, 0].tolist() == [0.0, 1.0]
    assert agent.buffer.rewards[:2, 0].tolist() == [1.0, 2.0]  # reward_scale applied
    assert agent.env_steps == 2


def test_critic_targets_terminal_vs_truncated_exactly() -> None:
    agent = small_agent(seed=5, gamma=0.9)
    # Make the target nets differ from the online nets so that the test sees which is used.
    with torch.no_grad():
        for p in [*agent.actor_target.parameters(), *agent.critic_target.parameters()]:
            p.add_(0.05)
    obs2 = np.array([[0.1, -0.2, 0.3, 0.0, 1.0]] * 2, np.float32)
    batch = ReplayBatch(
        obs=np.zeros((2, 5), np.float32),
        actions=np.zeros((2, 2), np.float32),
        rewards=np.array([[1.5], [1.5]], np.float32),
        next_obs=obs2,
        terminated=np.array([[1.0], [0.0]], np.float32),  # row 1: truncated (bootstraps)
    )
    with torch.no_grad():
        s2 = torch.as_tensor(obs2[:1])
        q_next = float(agent.critic_target(s2, agent.actor_target(s2)))
    y = agent.critic_targets(batch)[:, 0]
    assert y[0] == pytest.approx(1.5)  # terminal: r only
    assert y[1] == pytest.approx(1.5 + 0.9 * q_next, abs=1e-6)  # r + gamma Q'(s', mu'(s'))
    assert q_next != 0.0


# ----------------------------------------------------------------------------- noise
def test_ou_noise_per_dimension_mean_and_reset() -> None:
    noise = ActionNoise(
        "ou",
        2,
        np.random.default_rng(0),
        theta=(0.15, 0.15),
        sigma=(0.2, 0.0),
        mean=(0.0, 0.4),
        dt=1.0,
    )
    samples = np.array([noise.sample() for _ in range(4000)])
    assert abs(samples[:, 0].mean()) < 0.1
    assert samples[:, 0].std() == pytest.approx(0.2 / math.sqrt(2 * 0.15 - 0.15**2), rel=0.15)
    assert np.allclose(samples[:, 1], 0.4)  # sigma 0: stays at its mean
    lag1 = np.corrcoef(samples[:-1, 0], samples[1:, 0])[0, 1]
    assert lag1 == pytest.approx(0.85, abs=0.05)  # OU: correlated in time
    state = noise.state_dict()
    a = noise.sample()
    noise.load_state_dict(state)
    assert np.array_equal(noise.sample(), a)
    noise.reset()
    assert np.array_equal(noise.state, [0.0, 0.4])


def test_gaussian_none_noise_and_decay_schedule() -> None:
    g = ActionNoise(
        "gaussian",
        2,
        np.random.default_rng(0),
        theta=(0, 0),
        sigma=(0.1, 0.3),
        mean=(0.0, 0.0),
        dt=1.0,
    )
    s = np.array([g.sample() for _ in range(4000)])
    assert s.std(axis=0) == pytest.approx([0.1, 0.3], rel=0.1)
    assert abs(np.corrcoef(s[:-1, 0], s[1:, 0])[0, 1]) < 0.05
    none = ActionNoise(
        "none", 2, np.random.default_rng(0), theta=(0, 0), sigma=(1, 1), mean=(0, 0), dt=1.0
    )
    assert np.array_equal(none.sample(), [0.0, 0.0])
    sched = LinearSchedule(1.0, 0.1, 100)
    assert [sched(0), sched(50), sched(100), sched(1000)] == pytest.approx([1.0, 0.55, 0.1, 0.1])
    assert LinearSchedule(0.7, 0.0, 0)(10**6) == 0.7
    agent = small_agent(noise_type="none")
    obs = np.ones(5, np.float32)
    assert np.array_equal(agent.act(obs, explore=True), agent.act(obs, explore=False))


def test_act_shape_range_and_warmup() -> None:
    agent = small_agent(noise_sigma=5.0)
    a = agent.act(np.ones(5, np.float32))
    assert a.shape == (2,) and a.dtype == np.float32 and np.all(np.abs(a) <= 1)
    warm = small_agent(warmup_random_actions=True, learning_starts=100)
    acts = np.array([warm.act(np.zeros(5, np.float32)) for _ in range(200)])
    assert acts.min() < -0.8 and acts.max() > 0.8  # uniform, not actor + noise


# ----------------------------------------------------------------------------- updates
def test_default_update_uses_no_private_torch_api() -> None:
    import inspect

    from drl_safety.agents import ddpg

    default_path = [
        DDPGAgent._update,
        DDPGAgent._targets,
        DDPGAgent._check_finite,
        DDPGAgent._soft_update_targets,
        DDPGAgent._build_optimisers,
    ]
    source = "\n".join(inspect.getsource(f) for f in default_path)
    assert "torch._" not in source and "torch.ops" not in source
    assert "torch._" not in inspect.getsource(ddpg.DDPGAgent.act)
    assert isinstance(small_agent().critic_optim, torch.optim.Adam)


def test_same_seed_same_updates_different_seed_differs() -> None:
    def run(seed: int) -> list[torch.Tensor]:
        agent = small_agent(seed=seed)
        fill(agent, 100)
        for _ in range(20):
            agent.update()
        return all_params(agent)

    a, b, c = run(7), run(7), run(8)
    assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(torch.equal(x, y) for x, y in zip(a, c, strict=True))


def test_store_scales_the_reward_without_counting_a_step() -> None:
    agent = small_agent(reward_scale=0.5)
    obs = np.ones(5, np.float32)
    agent.store(obs, np.zeros(2, np.float32), 3.0, obs, True)
    assert (len(agent.buffer), agent.env_steps, agent.updates) == (1, 0, 0)
    agent.observe(obs, np.zeros(2, np.float32), 3.0, obs, False)
    batch = agent.buffer.sample(2)
    assert sorted(batch.rewards[:, 0].tolist()) == [1.5, 1.5] and agent.env_steps == 1


def test_observe_runs_updates_on_schedule() -> None:
    agent = small_agent(learning_starts=10, train_freq=2, gradient_steps=3)
    obs = np.zeros(5, np.float32)
    results = [agent.observe(obs, np.zeros(2, np.float32), 1.0, obs, False) for _ in range(14)]
    assert [r is not None for r in results] == [False] * 9 + [True, False, True, False, True]
    assert agent.updates == 3 * 3


def test_non_finite_loss_raises_and_leaves_the_critic_alone() -> None:
    agent = small_agent()
    batch = random_batch(np.random.default_rng(0), 8, 5)
    batch.rewards[3, 0] = np.nan
    before = [p.detach().clone() for p in agent.critic.parameters()]
    with pytest.raises(TrainingDivergedError, match="critic diverged") as err:
        agent.update_on_batch(batch)
    assert isinstance(err.value, DrlSafetyError)
    for p, q in zip(agent.critic.parameters(), before, strict=True):
        assert torch.equal(p.detach(), q)


def test_gradient_clipping_limits_the_step() -> None:
    batch = random_batch(np.random.default_rng(0), 8, 5)
    batch.rewards[:] = 1e4
    clipped = small_agent(max_grad_norm=1e-3)
    clipped.update_on_batch(batch)
    grads = [p.grad for p in clipped.critic.parameters() if p.grad is not None]
    norm = torch.linalg.vector_norm(torch.stack([torch.linalg.vector_norm(g) for g in grads]))
    assert float(norm) <= 1e-3 * 1.001


class _Bandit:
    """One-step task: obs s ~ U[-1, 1]^3, reward -|a - a*(s)|^2, always terminal."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    @staticmethod
    def best(s: np.ndarray) -> np.ndarray:
        return np.stack([0.6 * s[..., 0], 0.5 - 0.3 * s[..., 1]], axis=-1).astype(np.float32)

    def obs(self) -> np.ndarray:
        return self.rng.uniform(-1, 1, 3).astype(np.float32)


def test_learns_contextual_bandit_actor_and_q() -> None:
    env = _Bandit(0)
    agent = DDPGAgent(
        3,
        2,
        DDPGConfig.from_dict(
            {
                "actor_hidden": [64, 64],
                "critic_hidden": [64, 64],
                "actor_lr": 1e-3,
                "critic_lr": 3e-3,
                "batch_size": 64,
                "buffer_size": 5000,
                "learning_starts": 256,
                "noise_type": "gaussian",
                "noise_sigma": 0.4,
                "tau": 0.05,
            }
        ),
        seed=0,
    )
    for _ in range(2500):
        s = env.obs()
        a = agent.act(s)
        r = -float(np.sum((a - env.best(s)) ** 2))
        agent.observe(s, a, r, s, terminated=True)
    test = np.random.default_rng(1).uniform(-1, 1, (200, 3)).astype(np.float32)
    with torch.no_grad():
        mu = agent.actor(torch.as_tensor(test)).numpy()
    err = np.sqrt(np.mean(np.sum((mu - env.best(test)) ** 2, axis=1)))
    assert err < 0.15, f"actor RMS error to the optimal action {err:.3f}"
    q_best = agent.q_values(test, env.best(test))
    assert np.abs(q_best).mean() < 0.1  # optimal return 0
    off = np.clip(env.best(test) + 0.5, -1, 1)
    q_off = agent.q_values(test, off)
    true_off = -np.sum((off - env.best(test)) ** 2, axis=1)
    assert np.abs(q_off - true_off).mean() < 0.1


def test_q_bootstraps_through_truncation_and_not_through_termination() -> None:
    """A 3-step chain, reward 1 per step, gamma 0.5. Terminal at the end: Q = 1, 1.5, 1.75 by
    steps left. Cut by a time limit instead (truncated, never terminal): Q = 2 everywhere."""

    def train(terminal: bool) -> np.ndarray:
        agent = DDPGAgent(
            3,
            2,
            DDPGConfig.from_dict(
                {
                    "actor_hidden": [32],
                    "critic_hidden": [32, 32],
                    "gamma": 0.5,
                    "critic_lr": 3e-3,
                    "batch_size": 32,
                    "buffer_size": 3000,
                    "learning_starts": 64,
                    "tau": 0.05,
                }
            ),
            seed=1,
        )
        eye = np.eye(3, dtype=np.float32)
        for _ in range(700):
            for left in (2, 1, 0):
                nxt = eye[max(left - 1, 0)] if terminal else eye[left]
                agent.observe(
                    eye[left], agent.act(eye[left]), 1.0, nxt, terminated=terminal and left == 0
                )
        return agent.q_values(eye, np.zeros((3, 2), np.float32))

    assert train(terminal=True) == pytest.approx([1.0, 1.5, 1.75], abs=0.05)
    assert train(terminal=False) == pytest.approx([2.0, 2.0, 2.0], abs=0.05)


# ----------------------------------------------------------------------------- checkpoints
def test_checkpoint_round_trip_continues_identically(tmp_path: Path) -> None:
    agent = small_agent(seed=4)
    fill(agent, 50)
    for _ in range(5):
        agent.update()
    agent.act(np.ones(5, np.float32))  # advance the noise
    path = tmp_path / "run" / "ckpt.pt"
    save_checkpoint(path, agent, include_buffer=True, extra={"trainer": {"episode": 3}})
    assert [p.name for p in path.parent.iterdir()] == ["ckpt.pt"]  # no temporary left
    clone, extra = load_agent(path)
    assert extra == {"trainer": {"episode": 3}}
    assert (clone.env_steps, clone.updates, len(clone.buffer)) == (0, 5, 50)
    obs = np.ones(5, np.float32)
    assert np.array_equal(agent.act(obs), clone.act(obs))
    for _ in range(5):
        assert agent.update() == clone.update()
    assert all(torch.equal(x, y) for x, y in zip(all_params(agent), all_params(clone), strict=True))

    save_checkpoint(path, agent)  # replaces atomically; without buffer
    light, _ = load_agent(path)
    assert len(light.buffer) == 0 and light.updates == 10


def _payload(tmp_path: Path) -> tuple[Path, dict]:
    path = tmp_path / "ckpt.pt"
    save_checkpoint(path, small_agent())
    return path, torch.load(path, weights_only=True)


def test_corrupt_truncated_foreign_checkpoints_raise_checkpoint_error(tmp_path: Path) -> None:
    path, payload = _payload(tmp_path)
    data = path.read_bytes()

    def expect(match: str) -> None:
        with pytest.raises(CheckpointError, match=match) as err:
            load_agent(path)
        assert str(path) in str(err.value)

    path.write_bytes(data[: len(data) // 2])
    expect("not a readable")
    path.write_bytes(b"\x00garbage" * 10)
    expect("not a readable")
    torch.save({"weights": torch.zeros(3)}, path)
    expect("foreign file")
    torch.save(dict(payload, format_version=99), path)
    expect("format version 99")
    agent_state = dict(payload["agent"])
    del agent_state["critic_target"]
    torch.save(dict(payload, agent=agent_state), path)
    expect("missing keys.*critic_target")
    agent_state = dict(payload["agent"])
    agent_state["config"] = dict(agent_state["config"], actor_hidden=[16, 13])
    torch.save(dict(payload, agent=agent_state), path)
    expect("size mismatch|shape")
    agent_state = dict(payload["agent"])
    agent_state["config"] = dict(agent_state["config"], gamma=7.0)
    torch.save(dict(payload, agent=agent_state), path)
    expect("invalid stored config")
    path.unlink()
    expect("does not exist")
    assert read_checkpoint(_payload(tmp_path)[0])["format"] == CHECKPOINT_FORMAT


class _Evil:
    def __reduce__(self) -> tuple[object, tuple[str]]:
        return (print, ("code ran",))


def test_checkpoint_with_pickled_code_is_refused(tmp_path: Path, capsys) -> None:
    path = tmp_path / "evil.pt"
    torch.save({"format": CHECKPOINT_FORMAT, "format_version": 1, "agent": _Evil()}, path)
    with pytest.raises(CheckpointError, match="not a readable"):
        read_checkpoint(path)
    assert "code ran" not in capsys.readouterr().out


# ----------------------------------------------------------------------------- policy
def test_exported_policy_matches_actor_and_reads_safetensors(tmp_path: Path) -> None:
    from safetensors.numpy import load_file

    agent = small_agent(obs_dim=4)
    folder = export_policy(agent, tmp_path / "pol", obs_keys=None, metadata={"command": "x"})
    spec = json.loads((folder / "policy.json").read_text())
    assert spec["obs_dim"] == 4 and spec["training"]["command"] == "x"
    assert [layer["activation"] for layer in spec["layers"]] == ["relu", "relu", "tanh"]
    ours = read_safetensors(folder / "actor.safetensors")
    ref = load_file(str(folder / "actor.safetensors"))
    assert ours.keys() == ref.keys() and all(np.array_equal(ours[k], ref[k]) for k in ref)

    policy = DDPGPolicy.load(folder)
    assert policy.name == "ddpg"
    policy.reset(seed=3)
    obs = np.random.default_rng(0).standard_normal((20, 4)).astype(np.float32)
    with torch.no_grad():
        expected = agent.actor(torch.as_tensor(obs)).numpy()
    got = np.array([policy.act(o) for o in obs])
    assert got.dtype == np.float32 and got.shape == (20, 2)
    assert np.allclose(got, expected, atol=1e-6)
    assert np.allclose(DDPGPolicy.load(folder / "policy.json").act(obs[0]), expected[0], atol=1e-6)


def test_policy_on_observation_dicts_is_a_controller(tmp_path: Path) -> None:
    from drl_safety.controllers.base import Controller
    from drl_safety.env import sensors
    from drl_safety.env.spaces import observation_space

    space = observation_space()
    space.seed(0)
    obs = space.sample()
    flat = sensors.flatten(obs, sensors.DDPG_KEYS)
    agent = small_agent(obs_dim=flat.shape[0])
    divisors = {k: float(sensors.OBS_LAYOUT[k][3]) for k in sensors.DDPG_KEYS}
    folder = export_policy(
        agent,
        tmp_path / "pol",
        obs_keys=sensors.DDPG_KEYS,
        obs_normalisation={"divisors": divisors},
        action_names=("steering", "acceleration"),
    )
    policy: Controller = DDPGPolicy.load(folder)  # mypy checks the protocol
    assert policy.name == "ddpg" and callable(policy.reset) and callable(policy.act)
    action = policy.act(obs)
    assert action.shape == (2,) and action.dtype == np.float32
    assert np.allclose(action, agent.act(flat, explore=False), atol=1e-6)
    with pytest.raises(ValueError, match="shape"):
        policy.act({**obs, "track": np.zeros(7, np.float32)})

    spec = json.loads((folder / "policy.json").read_text())
    spec["obs_normalisation"]["divisors"]["speedX"] = 1.0
    (folder / "policy.json").write_text(json.dumps(spec))
    with pytest.raises(CheckpointError, match="normalisation"):
        DDPGPolicy.load(folder)


def test_policy_load_errors(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import drl_safety.controllers.ddpg_policy as mod

    monkeypatch.setattr(mod, "DEFAULT_POLICY_DIR", tmp_path / "missing")
    with pytest.raises(CheckpointError, match="no shipped DDPG policy"):
        DDPGPolicy.load()
    with pytest.raises(CheckpointError, match=r"no policy\.json"):
        DDPGPolicy.load(tmp_path)

    folder = export_policy(small_agent(), tmp_path / "pol", obs_keys=None)
    weights = folder / "actor.safetensors"
    good = weights.read_bytes()
    weights.write_bytes(good[:-40])
    with pytest.raises(CheckpointError, match="truncated"):
        DDPGPolicy.load(folder)
    weights.write_bytes(b"\x01\x02")
    with pytest.raises(CheckpointError, match="not a safetensors"):
        DDPGPolicy.load(folder)
    weights.write_bytes(good)
    spec_path = folder / "policy.json"
    spec = json.loads(spec_path.read_text())
    spec_path.write_text(json.dumps(dict(spec, format="something.else")))
    with pytest.raises(CheckpointError, match="foreign"):
        DDPGPolicy.load(folder)
    spec_path.write_text(json.dumps(dict(spec, obs_dim=6)))
    with pytest.raises(CheckpointError, match="shape mismatch"):
        DDPGPolicy.load(folder)
    spec_path.write_text("{not json")
    with pytest.raises(CheckpointError, match="unreadable"):
        DDPGPolicy.load(folder)


# ----------------------------------------------------------------------------- TD3 options
def test_td3_target_is_the_smaller_twin_value_with_clipped_smoothing() -> None:
    agent = small_agent(seed=6, gamma=0.9, twin_critics=True)
    assert agent.critic2 is not None and agent.critic2_target is not None
    with torch.no_grad():  # the second target critic: the first's, reading 1.0 higher
        agent.critic2_target.load_state_dict(agent.critic_target.state_dict())
        agent.critic2_target.out.bias.add_(1.0)
    obs2 = np.array([[0.1, -0.2, 0.3, 0.0, 1.0]], np.float32)
    batch = ReplayBatch(
        obs=np.zeros((1, 5), np.float32),
        actions=np.zeros((1, 2), np.float32),
        rewards=np.array([[0.5]], np.float32),
        next_obs=obs2,
        terminated=np.zeros((1, 1), np.float32),
    )
    with torch.no_grad():
        s2 = torch.as_tensor(obs2)
        a2 = agent.actor_target(s2)
        q1 = float(agent.critic_target(s2, a2))
        q2 = float(agent.critic2_target(s2, a2))
    assert q2 == pytest.approx(q1 + 1.0, abs=1e-6)
    assert agent.critic_targets(batch)[0, 0] == pytest.approx(0.5 + 0.9 * q1, abs=1e-6)
    with torch.no_grad():  # and the other way round
        agent.critic2_target.out.bias.sub_(2.0)
    assert agent.critic_targets(batch)[0, 0] == pytest.approx(0.5 + 0.9 * (q1 - 1.0), abs=1e-5)
    # smoothing: the noisy target action stays within +-clip of mu'(s') (and in [-1, 1])
    smooth = small_agent(seed=6, target_noise=5.0, target_noise_clip=0.1)
    seen = []
    original = smooth._critic_target_fn

    def spy(obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        seen.append(act.detach().clone())
        return original(obs, act)

    smooth._critic_target_fn = spy
    for _ in range(20):
        smooth.critic_targets(batch)
    mu = smooth.actor_target(torch.as_tensor(obs2)).detach()
    deltas = torch.cat([a - mu for a in seen])
    assert float(deltas.abs().max()) <= 0.1 + 1e-6
    assert float(deltas.abs().max()) > 0.09  # std 5 saturates at the clip: noise was added


def test_td3_policy_delay_updates_the_actor_and_targets_every_second_step() -> None:
    agent = small_agent(seed=7, twin_critics=True, policy_delay=2, tau=0.5)
    fill(agent, 50)
    actor0 = [p.detach().clone() for p in agent.actor.parameters()]
    target0 = [p.detach().clone() for p in agent.critic_target.parameters()]
    critic0 = [p.detach().clone() for p in agent.critic2.parameters()]  # type: ignore[union-attr]
    agent.update()  # update 1: critics only
    assert all(torch.equal(a, b) for a, b in zip(actor0, agent.actor.parameters(), strict=True))
    assert all(
        torch.equal(a, b) for a, b in zip(target0, agent.critic_target.parameters(), strict=True)
    )
    assert not all(
        torch.equal(a, b)
        for a, b in zip(critic0, agent.critic2.parameters(), strict=True)  # type: ignore[union-attr]
    )
    agent.update()  # update 2: actor and targets too
    assert not all(torch.equal(a, b) for a, b in zip(actor0, agent.actor.parameters(), strict=True))
    assert not all(
        torch.equal(a, b) for a, b in zip(target0, agent.critic_target.parameters(), strict=True)
    )


def test_td3_checkpoint_round_trip_keeps_the_twin(tmp_path: Path) -> None:
    agent = small_agent(seed=8, twin_critics=True, policy_delay=2, target_noise=0.2)
    fill(agent, 50)
    for _ in range(3):
        agent.update()
    path = tmp_path / "ckpt.pt"
    save_checkpoint(path, agent, include_buffer=True)
    clone, _ = load_agent(path)
    assert clone.critic2 is not None
    for _ in range(4):
        assert agent.update() == clone.update()
    for a, b in ((agent.critic2, clone.critic2), (agent.actor, clone.actor)):
        assert all(torch.equal(x, y) for x, y in zip(a.parameters(), b.parameters(), strict=True))
