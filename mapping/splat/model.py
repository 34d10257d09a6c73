"""The Gaussian map: N 3D Gaussians with view-dependent colour (real spherical harmonics, degree <= 3).

Parameters are stored unconstrained, as 3DGS does, and activated on use:
means (N, 3) world frame, metres; log_scales (N, 3) -> scales = exp; quats (N, 4) wxyz, kept unit
norm after every optimizer step; raw_opacities (N,) -> opacity = sigmoid; sh_dc (N, 3) degree-0
coefficients; sh_rest (N, K - 1, 3) higher-degree coefficients, K = (max_sh_degree + 1)^2.
RGB = SH(view direction) + 0.5, clamped at 0 (the 3DGS convention, so sh_dc = (rgb - 0.5) / C0).

Adding or removing Gaussians keeps the Adam state of every parameter aligned with the rows
(new rows start with zero moments), so training continues without a restart.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

PARAM_NAMES = ("means", "log_scales", "quats", "raw_opacities", "sh_dc", "sh_rest")
SH_C0 = 0.28209479177387814
_SH_C1 = 0.4886025119029199
_SH_C2 = (
    1.0925484305920792,
    -1.0925484305920792,
    0.31539156525252005,
    -1.0925484305920792,
    0.5462742152960396,
)
_SH_C3 = (
    -0.5900435899266435,
    2.890611442640554,
    -0.4570457994644658,
    0.3731763325901154,
    -0.4570457994644658,
    1.445305721320277,
    -0.5900435899266435,
)


def num_sh_coeffs(degree: int) -> int:
    """Number of SH basis functions up to ``degree``: (degree + 1)^2."""
    return (degree + 1) ** 2


def eval_sh(degree: int, sh: torch.Tensor, dirs: torch.Tensor) -> torch.Tensor:
    """Evaluate real SH (3DGS basis and sign convention) up to ``degree``.

    sh (N, K, 3) coefficients with K >= (degree + 1)^2; dirs (N, 3) unit view directions
    (camera centre -> Gaussian) in the world frame. Returns (N, 3).
    """
    if not 0 <= degree <= 3:
        raise ValueError(f"SH degree must be in 0..3, got {degree}")
    if sh.shape[1] < num_sh_coeffs(degree):
        raise ValueError(f"sh has {sh.shape[1]} coefficients, degree {degree} needs {num_sh_coeffs(degree)}")
    out = SH_C0 * sh[:, 0]
    if degree < 1:
        return out
    x, y, z = dirs[:, 0:1], dirs[:, 1:2], dirs[:, 2:3]
    out = out - _SH_C1 * y * sh[:, 1] + _SH_C1 * z * sh[:, 2] - _SH_C1 * x * sh[:, 3]
    if degree < 2:
        return out
    xx, yy, zz, xy, yz, xz = x * x, y * y, z * z, x * y, y * z, x * z
    out = (
        out
        + _SH_C2[0] * xy * sh[:, 4]
        + _SH_C2[1] * yz * sh[:, 5]
        + _SH_C2[2] * (2.0 * zz - xx - yy) * sh[:, 6]
        + _SH_C2[3] * xz * sh[:, 7]
        + _SH_C2[4] * (xx - yy) * sh[:, 8]
    )
    if degree < 3:
        return out
    return (
        out
        + _SH_C3[0] * y * (3 * xx - yy) * sh[:, 9]
        + _SH_C3[1] * xy * z * sh[:, 10]
        + _SH_C3[2] * y * (4 * zz - xx - yy) * sh[:, 11]
        + _SH_C3[3] * z * (2 * zz - 3 * xx - 3 * yy) * sh[:, 12]
        + _SH_C3[4] * x * (4 * zz - xx - yy) * sh[:, 13]
        + _SH_C3[5] * z * (xx - yy) * sh[:, 14]
        + _SH_C3[6] * x * (xx - 3 * yy) * sh[:, 15]
    )


def rgb_to_sh_dc(rgb: torch.Tensor) -> torch.Tensor:
    """(N, 3) RGB in [0, 1] -> (N, 3) degree-0 coefficients that render that colour from any view."""
    return (rgb - 0.5) / SH_C0


def inverse_sigmoid(x: torch.Tensor) -> torch.Tensor:
    return torch.log(x / (1.0 - x))


@dataclass(frozen=True)
class GaussianSnapshot:
    """A detached copy of the map's Gaussians (world frame, metres) for readers outside the trainer.

    means (N, 3) float32; scales (N, 3) float32 linear standard deviations; quats (N, 4) float32 unit
    wxyz; opacities (N,) float32 in [0, 1]; colors (N, 3) float32 in [0, 1] (SH degree 0 only).
    """

    means: np.ndarray
    scales: np.ndarray
    quats: np.ndarray
    opacities: np.ndarray
    colors: np.ndarray

    def __len__(self) -> int:
        return len(self.means)


class GaussianModel:
    """N Gaussians as leaf tensors (``params[name]``) plus the Adam optimizer that trains them.

    ``lrs`` maps each name in :data:`PARAM_NAMES` to its learning rate (one Adam param group each).
    ``active_sh_degree`` is the degree used for rendering; the trainer raises it up to
    ``max_sh_degree`` during training.
    """

    def __init__(self, lrs: dict[str, float], max_sh_degree: int = 3) -> None:
        if not 0 <= max_sh_degree <= 3:
            raise ValueError(f"max_sh_degree must be in 0..3, got {max_sh_degree}")
        missing = set(PARAM_NAMES) - set(lrs)
        if missing:
            raise ValueError(f"lrs lacks learning rates for {sorted(missing)}")
        self.max_sh_degree = max_sh_degree
        self.active_sh_degree = 0
        k = num_sh_coeffs(max_sh_degree)
        shapes = {
            "means": (0, 3),
            "log_scales": (0, 3),
            "quats": (0, 4),
            "raw_opacities": (0,),
            "sh_dc": (0, 3),
            "sh_rest": (0, k - 1, 3),
        }
        self.params = {name: torch.zeros(shapes[name], requires_grad=True) for name in PARAM_NAMES}
        self.optimizer = torch.optim.Adam(
            [{"params": [self.params[n]], "lr": lrs[n], "name": n} for n in PARAM_NAMES],
            eps=1e-15,
            fused=True,  # one kernel per parameter instead of a chain of elementwise ops
        )

    def __len__(self) -> int:
        return self.params["means"].shape[0]

    # Activated views (differentiable).
    @property
    def means(self) -> torch.Tensor:
        return self.params["means"]

    @property
    def scales(self) -> torch.Tensor:
        """(N, 3) linear standard deviations in metres."""
        return torch.exp(self.params["log_scales"])

    @property
    def quats(self) -> torch.Tensor:
        """(N, 4) unit wxyz quaternions."""
        return torch.nn.functional.normalize(self.params["quats"], dim=-1)

    @property
    def opacities(self) -> torch.Tensor:
        """(N,) opacities in (0, 1)."""
        return torch.sigmoid(self.params["raw_opacities"])

    def render_inputs(
        self, cam_center: torch.Tensor, ids: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Activated rows ``ids`` (K,) int64 for a render from camera centre ``cam_center`` (3,) world:
        means (K, 3), unit wxyz quats (K, 4), scales (K, 3), opacities (K,) and RGB (K, 3) at
        ``active_sh_degree``. Differentiable; only those rows get gradients.

        Rows first, then activations and SH: a view sees a tenth of a 300k-Gaussian room, and
        colouring all of them was most of a CPU training step."""
        p = self.params
        means = p["means"][ids]
        k = num_sh_coeffs(self.active_sh_degree)
        sh = torch.cat([p["sh_dc"][ids][:, None], p["sh_rest"][ids, : k - 1]], dim=1)
        dirs = torch.nn.functional.normalize(means - cam_center[None], dim=-1)
        rgb = torch.clamp(eval_sh(self.active_sh_degree, sh, dirs) + 0.5, min=0.0)
        quats = torch.nn.functional.normalize(p["quats"][ids], dim=-1)
        return means, quats, torch.exp(p["log_scales"][ids]), torch.sigmoid(p["raw_opacities"][ids]), rgb

    def new_rows(
        self, means: torch.Tensor, scales: torch.Tensor, rgb: torch.Tensor, opacity: float
    ) -> dict[str, torch.Tensor]:
        """Raw parameter rows for isotropic Gaussians: means (M, 3), scales (M,) metres, rgb (M, 3)."""
        m = means.shape[0]
        quats = torch.zeros(m, 4)
        quats[:, 0] = 1.0
        return {
            "means": means.float(),
            "log_scales": torch.log(scales.float().clamp(min=1e-6))[:, None].repeat(1, 3),
            "quats": quats,
            "raw_opacities": inverse_sigmoid(torch.full((m,), float(opacity))),
            "sh_dc": rgb_to_sh_dc(rgb.float()),
            "sh_rest": torch.zeros(m, num_sh_coeffs(self.max_sh_degree) - 1, 3),
        }

    def _replace(self, name: str, value: torch.Tensor, edit_state) -> None:
        """Swap parameter ``name`` for ``value`` (a tensor of its own: it becomes the parameter, not a
        copy; at 300k Gaussians a copy of every parameter was a quarter of an append) and apply
        ``edit_state`` to its Adam moments."""
        old = self.params[name]
        new = value.detach().requires_grad_(True)
        group = next(g for g in self.optimizer.param_groups if g["name"] == name)
        state = self.optimizer.state.pop(old, None)
        if state:
            state["exp_avg"] = edit_state(state["exp_avg"])
            state["exp_avg_sq"] = edit_state(state["exp_avg_sq"])
            self.optimizer.state[new] = state
        group["params"] = [new]
        self.params[name] = new

    def append(self, rows: dict[str, torch.Tensor]) -> None:
        """Add Gaussians given raw rows for every name in :data:`PARAM_NAMES` (same leading M)."""
        counts = {rows[n].shape[0] for n in PARAM_NAMES}
        if len(counts) != 1:
            raise ValueError(f"rows disagree on the number of Gaussians: {counts}")
        for name in PARAM_NAMES:
            value = rows[name].to(self.params[name].dtype)
            if value.shape[1:] != self.params[name].shape[1:]:
                raise ValueError(f"{name} rows must have shape (M, {tuple(self.params[name].shape[1:])})")
            self._replace(
                name,
                torch.cat([self.params[name].detach(), value]),
                lambda s, v=value: torch.cat([s, torch.zeros_like(v)]),
            )

    @torch.no_grad()
    def overwrite(self, ids: torch.Tensor, rows: dict[str, torch.Tensor]) -> None:
        """Replace Gaussians ``ids`` (M,) int64, distinct, in place by raw ``rows`` (as :meth:`append`,
        same M) and zero their Adam moments: O(M), where removing rows and appending new ones copied
        every parameter and moment (a quarter second per seeded view at 300k Gaussians)."""
        for name in PARAM_NAMES:
            p = self.params[name]
            value = rows[name].to(p.dtype)
            if value.shape != (len(ids), *p.shape[1:]):
                raise ValueError(f"{name} rows must have shape ({len(ids)}, {tuple(p.shape[1:])})")
            p[ids] = value
            state = self.optimizer.state.get(p)
            if state:
                state["exp_avg"][ids] = 0.0
                state["exp_avg_sq"][ids] = 0.0

    def keep(self, mask: torch.Tensor) -> None:
        """Keep only the Gaussians where ``mask`` (N,) bool is true."""
        if mask.shape != (len(self),) or mask.dtype != torch.bool:
            raise ValueError(
                f"mask must be a bool tensor of shape ({len(self)},), got {mask.dtype} {mask.shape}"
            )
        for name in PARAM_NAMES:
            self._replace(name, self.params[name].detach()[mask], lambda s: s[mask])

    @torch.no_grad()
    def normalize_quats(self) -> None:
        """Re-project quats onto the unit sphere (after an optimizer step)."""
        q = self.params["quats"]
        q.copy_(torch.nn.functional.normalize(q, dim=-1))

    @torch.no_grad()
    def snapshot(self) -> GaussianSnapshot:
        """A :class:`GaussianSnapshot` copy (take it under the trainer's lock while training runs)."""

        def arr(t: torch.Tensor) -> np.ndarray:
            return t.detach().to("cpu", torch.float32).numpy().copy()

        dc = torch.clamp(self.params["sh_dc"] * SH_C0 + 0.5, 0.0, 1.0)
        return GaussianSnapshot(
            arr(self.means), arr(self.scales), arr(self.quats), arr(self.opacities), arr(dc)
        )

    def tensors(self) -> dict[str, torch.Tensor]:
        """Parameters and Adam moments as plain tensors (``adam.<name>.exp_avg`` etc.)."""
        out = {n: self.params[n].detach().contiguous() for n in PARAM_NAMES}
        for name in PARAM_NAMES:
            state = self.optimizer.state.get(self.params[name])
            if state:
                out[f"adam.{name}.exp_avg"] = state["exp_avg"].contiguous()
                out[f"adam.{name}.exp_avg_sq"] = state["exp_avg_sq"].contiguous()
                out[f"adam.{name}.step"] = torch.as_tensor(state["step"], dtype=torch.float32).reshape(1)
        return out

    def load_tensors(self, tensors: dict[str, torch.Tensor]) -> None:
        """Restore what :meth:`tensors` produced (parameters and, where present, Adam moments)."""
        for name in PARAM_NAMES:
            if name not in tensors:
                raise KeyError(f"saved model lacks tensor {name!r}")
            value = tensors[name]
            if value.shape[1:] != self.params[name].shape[1:]:
                raise ValueError(
                    f"saved {name} has shape {tuple(value.shape)}, "
                    f"expected (N, {tuple(self.params[name].shape[1:])})"
                )
            # Moments of another row count would be read out of bounds by the fused Adam kernel: without
            # saved ones the parameter starts fresh; saved ones must match it.
            self._replace(name, value.clone(), lambda s: s)
            self.optimizer.state.pop(self.params[name], None)
            if f"adam.{name}.exp_avg" in tensors:
                moments = {k: tensors[f"adam.{name}.{k}"] for k in ("exp_avg", "exp_avg_sq")}
                for k, moment in moments.items():
                    if moment.shape != value.shape:
                        raise ValueError(
                            f"saved adam.{name}.{k} has shape {tuple(moment.shape)}, "
                            f"expected {tuple(value.shape)} (that of {name})"
                        )
                self.optimizer.state[self.params[name]] = {
                    "step": torch.tensor(float(tensors[f"adam.{name}.step"].item())),
                    **{k: moment.clone() for k, moment in moments.items()},
                }
