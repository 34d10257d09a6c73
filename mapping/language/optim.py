"""RowAdam: SparseAdam's lazy Adam update for hash tables, without a sort per step.

``torch.optim.SparseAdam`` coalesces (sorts) every sparse gradient before its update. The field's
training gathers each distinct table row once (:func:`mapping.language.field.distinct_rows`), so
its gradients already hold strictly increasing, unique row indices; RowAdam checks that in O(R) and
coalesces only when it does not hold. The update is SparseAdam's, row for row: only the rows a step
touched change, and their moments decay only when touched.
"""

from __future__ import annotations

import math

import torch


class RowAdam(torch.optim.Optimizer):
    """Lazy Adam over parameters with sparse gradients whose indices address rows (dim 0)."""

    def __init__(
        self, params, lr: float = 1e-3, betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8
    ) -> None:
        if lr <= 0 or eps <= 0 or not all(0.0 <= b < 1.0 for b in betas):
            raise ValueError(f"RowAdam: need lr > 0, eps > 0, betas in [0, 1); got {lr}, {eps}, {betas}")
        super().__init__(params, {"lr": lr, "betas": betas, "eps": eps})

    @torch.no_grad()
    def step(self, closure=None):  # noqa: D102 (torch.optim.Optimizer.step)
        if closure is not None:
            raise ValueError("RowAdam does not take a closure")
        for group in self.param_groups:
            lr, (b1, b2), eps = group["lr"], group["betas"], group["eps"]
            for p in group["params"]:
                g = p.grad
                if g is None:
                    continue
                if not g.is_sparse:
                    raise ValueError("RowAdam needs sparse gradients (e.g. from F.embedding(sparse=True))")
                rows, vals = g._indices()[0], g._values()
                if rows.numel() > 1 and not bool((rows[1:] > rows[:-1]).all()):
                    g = g.coalesce()
                    rows, vals = g.indices()[0], g.values()
                state = self.state[p]
                if not state:
                    state["step"] = 0
                    state["exp_avg"] = torch.zeros_like(p)
                    state["exp_avg_sq"] = torch.zeros_like(p)
                state["step"] += 1
                m = state["exp_avg"][rows].lerp_(vals, 1.0 - b1)
                v = state["exp_avg_sq"][rows].mul_(b2).addcmul_(vals, vals, value=1.0 - b2)
                state["exp_avg"][rows] = m
                state["exp_avg_sq"][rows] = v
                step_size = lr * math.sqrt(1.0 - b2 ** state["step"]) / (1.0 - b1 ** state["step"])
                p.index_add_(0, rows, m.div_(v.sqrt_().add_(eps)), alpha=-step_size)
