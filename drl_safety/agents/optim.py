"""Adam over a fixed list of parameters and gradient buffers, one fused kernel per step.

Numerically the same as ``torch.optim.Adam(fused=True)`` (it calls the same kernel), without the
per-step Python bookkeeping of ``torch.optim`` (parameter grouping, state dict lookups), which
for the 400-300 critic cost ~120 us a step, 70 % of the kernel's own time. Gradients live in given
buffers (the hand-written backward passes write into them), not in ``param.grad``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch


class FusedAdam:
    """Adam (Kingma & Ba 2015) with L2 ``weight_decay`` added to the gradient (not AdamW)."""

    def __init__(
        self,
        params: Sequence[torch.Tensor],
        grads: Sequence[torch.Tensor],
        *,
        lr: float,
        betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-8,
        weight_decay: float = 0.0,
    ) -> None:
        if len(params) != len(grads):
            raise ValueError(f"{len(params)} parameters but {len(grads)} gradient buffers")
        self.params = [p.detach() for p in params]
        self.grads = list(grads)
        self.lr = float(lr)
        self.betas = (float(betas[0]), float(betas[1]))
        self.eps = float(eps)
        self.weight_decay = float(weight_decay)
        self.exp_avg = [torch.zeros_like(p) for p in self.params]
        self.exp_avg_sq = [torch.zeros_like(p) for p in self.params]
        self.step_count = torch.zeros((), dtype=torch.float32)
        self._steps = [self.step_count] * len(self.params)  # the kernel only reads them
        self._fused = hasattr(torch, "_fused_adam_")

    def step(self) -> None:
        """One Adam step of every parameter from its gradient buffer."""
        self.step_count.add_(1.0)
        if self._fused:
            torch._fused_adam_(
                self.params,
                self.grads,
                self.exp_avg,
                self.exp_avg_sq,
                [],
                self._steps,
                lr=self.lr,
                beta1=self.betas[0],
                beta2=self.betas[1],
                weight_decay=self.weight_decay,
                eps=self.eps,
                amsgrad=False,
                maximize=False,
            )
            return
        torch.optim.adam.adam(  # pragma: no cover - torch builds without the fused CPU kernel
            self.params,
            self.grads,
            self.exp_avg,
            self.exp_avg_sq,
            [],
            [s.clone() for s in self._steps],
            foreach=True,
            amsgrad=False,
            beta1=self.betas[0],
            beta2=self.betas[1],
            lr=self.lr,
            weight_decay=self.weight_decay,
            eps=self.eps,
            maximize=False,
        )

    def state_dict(self) -> dict[str, Any]:
        return {
            "lr": self.lr,
            "betas": list(self.betas),
            "eps": self.eps,
            "weight_decay": self.weight_decay,
            "step": float(self.step_count),
            "exp_avg": [t.clone() for t in self.exp_avg],
            "exp_avg_sq": [t.clone() for t in self.exp_avg_sq],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore moments and step count (hyper-parameters stay those of the constructor).

        Raises:
            ValueError: the number or shapes of the moment tensors differ.
        """
        for key in ("exp_avg", "exp_avg_sq"):
            tensors = state[key]
            if len(tensors) != len(self.params):
                raise ValueError(
                    f"optimizer {key}: {len(tensors)} tensors, expected {len(self.params)}"
                )
            for i, (dst, src) in enumerate(zip(getattr(self, key), tensors, strict=True)):
                if tuple(src.shape) != tuple(dst.shape):
                    raise ValueError(
                        f"optimizer {key}[{i}]: shape {tuple(src.shape)}, expected "
                        f"{tuple(dst.shape)}"
                    )
                dst.copy_(src)
        self.step_count.fill_(float(state["step"]))
