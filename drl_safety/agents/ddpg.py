"""Deep Deterministic Policy Gradient (Lillicrap et al. 2016), paper eqs 14-15.

Read top to bottom: :class:`DDPGAgent` owns the actor, critic, their targets, two Adam
optimisers, the replay buffer and the exploration noise. :meth:`DDPGAgent.observe` stores a
transition and runs the gradient updates that are due; :meth:`DDPGAgent.update_on_batch` is one
update:

    y      = r + gamma * (1 - terminated) * Q'(s', mu'(s'))       (no gradient)
    L_Q    = mean (Q(s, a) - y)^2                                  (eq 14)
    L_mu   = -mean Q(s, mu(s))                                     (eq 15, gradient to actor only)
    theta' <- theta' + tau * (theta - theta')                      (both targets)

With ``twin_critics``, ``policy_delay`` and ``target_noise`` (TD3, Fujimoto et al. 2018; all off
by default) the target is ``r + gamma (1 - terminated) min_i Q_i'(s', clip(mu'(s') + eps))``
with ``eps ~ clip(N(0, target_noise), +-target_noise_clip)``, both critics regress on it (one
optimiser over the summed losses), and the actor (on ``Q_1``) and the targets update every
``policy_delay`` critic updates.

The update is plain autograd with ``torch.optim.Adam(fused=True)``, public torch API only: the
critic's weights are frozen while the actor loss back-propagates, so that pass computes only
what the actor needs. (Hand-written backward passes with a private fused-Adam kernel, which
trained the shipped policy, were measured against it end to end and removed: ~11 % less
training wall-clock, below the 25 % that would have paid for a second update path.)

The agent knows only array shapes: obs (obs_dim,) float32, actions (action_dim,) in [-1, 1].
Randomness flows from ``seed`` through its own numpy generators and a torch generator; no global
RNG is touched. ``torch.set_flush_denormal`` and ``torch.set_num_threads`` are process-wide and
set from the config when an agent is created.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch

from drl_safety.agents.actor_critic import Actor, Critic
from drl_safety.agents.buffer import ReplayBatch, ReplayBuffer
from drl_safety.agents.config import DDPGConfig
from drl_safety.agents.noise import ActionNoise, LinearSchedule
from drl_safety.errors import DrlSafetyError


class TrainingDivergedError(DrlSafetyError, RuntimeError):
    """A loss or gradient became NaN/inf; the update was not applied to that network."""


class UpdateStats(NamedTuple):
    """Means over the gradient steps of one training round."""

    critic_loss: float
    actor_loss: float
    mean_q: float  # mean Q(s, a) over the sampled minibatches (paper Fig 5 "average Q")


def configure_torch(config: DDPGConfig) -> None:
    """Apply the process-wide torch settings of ``config`` (flush-denormal, threads)."""
    torch.set_flush_denormal(config.flush_denormal)
    if config.torch_threads > 0 and torch.get_num_threads() != config.torch_threads:
        torch.set_num_threads(config.torch_threads)


class DDPGAgent:
    """DDPG actor-critic with replay and exploration noise (see module docstring)."""

    def __init__(
        self, obs_dim: int, action_dim: int, config: DDPGConfig | None = None, seed: int = 0
    ) -> None:
        self.config = config = config if config is not None else DDPGConfig()
        self.obs_dim = int(obs_dim)
        self.action_dim = int(action_dim)
        self.seed = int(seed)
        configure_torch(config)

        buffer_seq, noise_seq = np.random.SeedSequence(self.seed).spawn(2)
        self.torch_generator = torch.Generator().manual_seed(self.seed)
        self._build_networks()
        self._build_optimisers()

        # Forward passes used for acting and targets (compiled when asked).
        self._actor_fn: Any = self.actor
        self._actor_target_fn: Any = self.actor_target
        self._critic_target_fn: Any = self.critic_target
        self._critic2_target_fn: Any = self.critic2_target
        if config.compile:
            self._actor_fn = torch.compile(self.actor)
            self._actor_target_fn = torch.compile(self.actor_target)
            self._critic_target_fn = torch.compile(self.critic_target)
            if self.critic2_target is not None:
                self._critic2_target_fn = torch.compile(self.critic2_target)
        self._last_actor_loss = 0.0  # reported on the critic-only updates of policy_delay

        self.buffer = ReplayBuffer(
            config.buffer_size, obs_dim, action_dim, np.random.default_rng(buffer_seq)
        )
        self.noise_rng = np.random.default_rng(noise_seq)
        self.noise = ActionNoise.from_config(config, action_dim, self.noise_rng)
        self.noise_schedule = LinearSchedule(
            config.noise_scale_initial, config.noise_scale_final, config.noise_decay_steps
        )
        self.env_steps = 0
        self.updates = 0

        # Sampling writes into these arrays; the tensors share their memory (no per-step tensors).
        self._batch_np = self.buffer.empty_batch(config.batch_size)
        self._batch_t = tuple(torch.from_numpy(a) for a in self._batch_np)
        self._obs_np = np.empty((1, obs_dim), np.float32)
        self._obs_t = torch.from_numpy(self._obs_np)

    def _build_networks(self) -> None:
        """Actor, critic (seeded by ``torch_generator``) and their target copies."""
        config = self.config
        self.actor = Actor(
            self.obs_dim,
            self.action_dim,
            config.actor_hidden,
            final_init=config.final_init,
            generator=self.torch_generator,
        )
        self.critic = self._new_critic()
        self.critic2: Critic | None = None
        self.critic2_target: Critic | None = None
        if config.twin_critics:
            self.critic2 = self._new_critic()
            self.critic2_target = copy.deepcopy(self.critic2).requires_grad_(False)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        critics = [self.critic] if self.critic2 is None else [self.critic, self.critic2]
        targets = [self.critic_target]
        if self.critic2_target is not None:
            targets.append(self.critic2_target)
        self._actor_params = list(self.actor.parameters())
        self._critic_params = [p for c in critics for p in c.parameters()]
        self._online_params = [*self._actor_params, *self._critic_params]
        self._target_params = [
            *self.actor_target.parameters(),
            *(p for t in targets for p in t.parameters()),
        ]

    def _new_critic(self) -> Critic:
        """A critic of the config's shape, initialised from ``torch_generator``."""
        config = self.config
        return Critic(
            self.obs_dim,
            self.action_dim,
            config.critic_hidden,
            action_layer=config.critic_action_layer,
            final_init=config.final_init,
            generator=self.torch_generator,
        )

    def _build_optimisers(self) -> None:
        """One Adam per network (the critic's with L2 weight decay)."""
        config = self.config
        self.actor_optim = torch.optim.Adam(self._actor_params, lr=config.actor_lr, fused=True)
        self.critic_optim = torch.optim.Adam(
            self._critic_params,
            lr=config.critic_lr,
            weight_decay=config.critic_weight_decay,
            fused=True,
        )

    # ------------------------------------------------------------------ acting
    def act(self, obs: np.ndarray, explore: bool = True) -> np.ndarray:
        """Action (action_dim,) float32 in [-1, 1] for one observation (obs_dim,).

        With ``explore``, scaled exploration noise is added (or, with
        ``warmup_random_actions``, a uniform random action before ``learning_starts``).
        """
        if (
            explore
            and self.config.warmup_random_actions
            and (self.env_steps < self.config.learning_starts)
        ):
            return self.noise_rng.uniform(-1.0, 1.0, self.action_dim).astype(np.float32)
        self._obs_np[0] = obs
        with torch.no_grad():
            action = self._actor_fn(self._obs_t)[0].numpy().astype(np.float64)
        if explore:
            action = action + self.noise_schedule(self.env_steps) * self.noise.sample()
        return np.clip(action, -1.0, 1.0).astype(np.float32)

    def reset_noise(self) -> None:
        """Call at the start of each episode (restarts the OU process at its mean)."""
        self.noise.reset()

    def noise_scale(self) -> float:
        return self.noise_schedule(self.env_steps)

    # ------------------------------------------------------------------ learning
    def observe(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: float,
        next_obs: np.ndarray,
        terminated: bool,
    ) -> UpdateStats | None:
        """Store one transition and run the gradient updates that are due.

        ``terminated`` is True only for terminal states (not time-limit truncation). The reward
        is multiplied by ``config.reward_scale`` before storage. Returns the round's stats, or
        None when no update ran at this step.
        """
        cfg = self.config
        self.store(obs, action, reward, next_obs, terminated)
        self.env_steps += 1
        if (
            self.env_steps >= cfg.learning_starts
            and len(self.buffer) >= cfg.batch_size
            and self.env_steps % cfg.train_freq == 0
        ):
            return self.update(cfg.gradient_steps)
        return None

    def store(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: float,
        next_obs: np.ndarray,
        terminated: bool,
    ) -> None:
        """Store a transition (reward times ``config.reward_scale``) without counting an env
        step or updating: :meth:`observe` calls it, and so do callers adding transitions the
        env did not make (e.g. the trainer's left-right mirror images)."""
        self.buffer.add(obs, action, float(reward) * self.config.reward_scale, next_obs, terminated)

    def update(self, gradient_steps: int = 1) -> UpdateStats:
        """Run ``gradient_steps`` updates on minibatches sampled from the replay buffer."""
        totals = np.zeros(3)
        for _ in range(gradient_steps):
            self.buffer.sample(self.config.batch_size, out=self._batch_np)
            totals += self._update(*self._batch_t)
        totals /= gradient_steps
        return UpdateStats(float(totals[0]), float(totals[1]), float(totals[2]))

    def update_on_batch(self, batch: ReplayBatch) -> UpdateStats:
        """One update on a given batch (numpy arrays, rewards already scaled)."""
        tensors = [torch.as_tensor(np.asarray(a, dtype=np.float32)) for a in batch]
        critic_loss, actor_loss, mean_q = self._update(*tensors)
        return UpdateStats(critic_loss, actor_loss, mean_q)

    def critic_targets(self, batch: ReplayBatch) -> np.ndarray:
        """The critic regression targets y (B, 1) of eq 14 for a batch, from the target nets."""
        b = [torch.as_tensor(np.asarray(a, dtype=np.float32)) for a in batch]
        with torch.no_grad():
            return self._targets(b[2], b[3], b[4]).numpy()

    def q_values(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Q(s, a) of the online critic, shape (B,)."""
        with torch.no_grad():
            q = self.critic(
                torch.as_tensor(np.asarray(obs, np.float32)),
                torch.as_tensor(np.asarray(actions, np.float32)),
            )
        return q[:, 0].numpy()

    def _targets(
        self, rewards: torch.Tensor, next_obs: torch.Tensor, terminated: torch.Tensor
    ) -> torch.Tensor:
        cfg = self.config
        a_next = self._actor_target_fn(next_obs)
        if cfg.target_noise > 0.0:  # TD3 target policy smoothing
            eps = torch.randn(a_next.shape, generator=self.torch_generator) * cfg.target_noise
            a_next = (a_next + eps.clamp(-cfg.target_noise_clip, cfg.target_noise_clip)).clamp(
                -1.0, 1.0
            )
        q_next = self._critic_target_fn(next_obs, a_next)
        if self.critic2_target is not None:  # TD3 clipped double Q
            q_next = torch.minimum(q_next, self._critic2_target_fn(next_obs, a_next))
        # y = r + gamma * (1 - terminated) * Q'(s', mu'(s')); truncation is stored as 0.
        return torch.addcmul(rewards, 1.0 - terminated, q_next, value=self.config.gamma)

    def _update(
        self,
        obs: torch.Tensor,
        actions: torch.Tensor,
        rewards: torch.Tensor,
        next_obs: torch.Tensor,
        terminated: torch.Tensor,
    ) -> tuple[float, float, float]:
        with torch.no_grad():
            target = self._targets(rewards, next_obs, terminated)

        # Critic: L_Q = mean (Q(s, a) - y)^2 (eq 14).
        q = self.critic(obs, actions)
        critic_loss = (q - target).square().mean()
        if self.critic2 is not None:
            critic_loss = critic_loss + (self.critic2(obs, actions) - target).square().mean()
        self.critic_optim.zero_grad()
        critic_loss.backward()
        self._check_finite("critic", critic_loss, [p.grad for p in self._critic_params])
        self.critic_optim.step()

        if (self.updates + 1) % self.config.policy_delay != 0:  # TD3: a critic-only update
            self.updates += 1
            c, m = torch.stack((critic_loss.detach(), q.detach().mean())).tolist()
            return c, self._last_actor_loss, m

        # Actor: L_mu = -mean Q(s, mu(s)) with the updated critic (eq 15); the critic's weights
        # are frozen meanwhile, so the backward pass computes only what the actor needs.
        self.critic.requires_grad_(False)
        try:
            actor_loss = -self.critic(obs, self.actor(obs)).mean()
            self.actor_optim.zero_grad()
            actor_loss.backward()
        finally:
            self.critic.requires_grad_(True)
        self._check_finite("actor", actor_loss, [p.grad for p in self._actor_params])
        self.actor_optim.step()

        self._soft_update_targets()
        self.updates += 1
        c, a, m = torch.stack(
            (critic_loss.detach(), actor_loss.detach(), q.detach().mean())
        ).tolist()
        self._last_actor_loss = a
        return c, a, m

    def _soft_update_targets(self) -> None:
        """theta' <- theta' + tau (theta - theta') for both target networks."""
        with torch.no_grad():
            for target, online in zip(self._target_params, self._online_params, strict=True):
                target.lerp_(online, self.config.tau)

    def _check_finite(self, net: str, loss: torch.Tensor, grads: list[torch.Tensor | None]) -> None:
        """Raise TrainingDivergedError unless loss and gradients are finite; clip if asked."""
        tensors = [g for g in grads if g is not None]
        with torch.no_grad():
            norm = torch.nn.utils.get_total_norm(tensors)
            if not bool(torch.isfinite(loss) & torch.isfinite(norm)):
                raise TrainingDivergedError(
                    f"{net} diverged at update {self.updates + 1} (env step {self.env_steps}): "
                    f"loss={float(loss):.6g}, gradient norm={float(norm):.6g}; the {net} update "
                    f"was not applied. Try a lower {net}_lr or reward_scale, or max_grad_norm > 0."
                )
            max_norm = self.config.max_grad_norm
            if max_norm > 0 and float(norm) > max_norm:
                for g in tensors:
                    g.mul_(max_norm / (float(norm) + 1e-6))

    # ------------------------------------------------------------------ state
    def state_dict(self, include_buffer: bool = False) -> dict[str, Any]:
        """Everything needed to continue training exactly (tensors and plain Python types)."""
        buffer_state = self.buffer.state_dict(include_data=include_buffer)
        if include_buffer:
            buffer_state["data"] = {k: torch.from_numpy(v) for k, v in buffer_state["data"].items()}
        return {
            "obs_dim": self.obs_dim,
            "action_dim": self.action_dim,
            "seed": self.seed,
            "config": self.config.to_dict(),
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            **(
                {
                    "critic2": self.critic2.state_dict(),
                    "critic2_target": self.critic2_target.state_dict(),
                }
                if self.critic2 is not None and self.critic2_target is not None
                else {}
            ),
            "actor_optim": self.actor_optim.state_dict(),
            "critic_optim": self.critic_optim.state_dict(),
            "noise": self.noise.state_dict(),
            "torch_generator": self.torch_generator.get_state(),
            "counters": {"env_steps": self.env_steps, "updates": self.updates},
            "buffer": buffer_state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict` (raises KeyError/ValueError/RuntimeError on mismatch)."""
        if (state["obs_dim"], state["action_dim"]) != (self.obs_dim, self.action_dim):
            raise ValueError(
                f"dimensions (obs {state['obs_dim']}, action {state['action_dim']}) differ from "
                f"this agent's (obs {self.obs_dim}, action {self.action_dim})"
            )
        names = ["actor", "critic", "actor_target", "critic_target"]
        if self.critic2 is not None:
            names += ["critic2", "critic2_target"]
        for name in names:
            getattr(self, name).load_state_dict(state[name])
        self.actor_optim.load_state_dict(state["actor_optim"])
        self.critic_optim.load_state_dict(state["critic_optim"])
        self.noise.load_state_dict(state["noise"])
        self.torch_generator.set_state(state["torch_generator"])
        self.env_steps = int(state["counters"]["env_steps"])
        self.updates = int(state["counters"]["updates"])
        buffer_state = dict(state["buffer"])
        if buffer_state.get("data") is not None:
            buffer_state["data"] = {k: v.numpy() for k, v in buffer_state["data"].items()}
        self.buffer.load_state_dict(buffer_state)

    def save(
        self, path: str | Path, *, include_buffer: bool = False, extra: dict[str, Any] | None = None
    ) -> None:
        """Write a checkpoint atomically (see :mod:`drl_safety.agents.checkpoint`)."""
        from drl_safety.agents.checkpoint import save_checkpoint

        save_checkpoint(path, self, include_buffer=include_buffer, extra=extra)

    @classmethod
    def load(cls, path: str | Path) -> DDPGAgent:
        """Rebuild an agent from a checkpoint (raises CheckpointError)."""
        from drl_safety.agents.checkpoint import load_agent

        return load_agent(path)[0]
