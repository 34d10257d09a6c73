"""Training of the language field jointly with the splat (LEGS).

Per step (:meth:`LanguageTrainer.step`, registered as a co-trainer of the splat
:class:`~mapping.splat.trainer.Trainer` and called from its background loop under its lock):
1. draw a splat keyframe whose crop pyramid is embedded (:class:`~mapping.language.pyramid.PyramidWorker`
   embeds keyframes on its own thread as they arrive), with probability proportional to
   1 / (1 + language steps it has had), so new views are learnt first;
2. draw random pixels (``pixel_fraction`` of the image, at most ``max_pixels``) that the splat covers
   (alpha > ``min_alpha``), and the blend weights of the Gaussians composited at each of them
   (:func:`mapping.splat.rasterize.pixel_weights`: the rasterizer's tiles and alpha rules, but
   only at those pixels, no image rendered; geometry detached, so the language loss never moves
   the splat);
3. evaluate the hash features (96-D) at the means of those Gaussians only and composite them at the
   drawn pixels with those weights (a sparse (pixels x Gaussians) product: exactly what a 96-channel
   feature render gives there), normalised by the composited weight (a convex combination of
   per-Gaussian features, like those a query evaluates); append the metric scale
   s = crop_fraction * H / fy * depth (the physical size of the crop at that pixel, LERF), and run
   the MLP;
4. Huber loss (delta 1.25) against the crop-pyramid target at one random crop scale per image
   (uniform in robot.yaml ``language.crop_pyramid``), lazy Adam on the hash tables
   (:class:`~mapping.language.optim.RowAdam`), Adam on the MLP.

The field box is fixed at the first step: a cube of ``half_extent_m`` around the median Gaussian.
"""

from __future__ import annotations

import threading
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from mapping.language.encoders.base import Encoder
from mapping.language.field import FieldConfig, LanguageField, distinct_rows
from mapping.language.optim import RowAdam
from mapping.language.pyramid import PyramidWorker
from mapping.splat.rasterize import pixel_weights


@dataclass
class LanguageTrainerConfig:
    """Optimisation settings of the field (robot-independent; the robot's are in robot.yaml ``language``)."""

    field: FieldConfig = field(default_factory=FieldConfig)
    every: int = 1  # one language step after every this many splat steps
    lr_tables: float = 5e-2  # LERF: 1e-2 over ~30k GPU steps; CPU runs get ~100x fewer
    lr_mlp: float = 5e-3
    huber_delta: float = 1.25  # LERF / LEGS
    min_alpha: float = 0.5  # pixels the splat covers less than this are not supervised
    max_pixels: int = 4096  # cap on supervised pixels per step (LERF trains 4096 rays per step)
    max_per_pixel: int = 128  # Gaussians composited per pixel (front to back; ~99% of the weight)
    half_extent_m: float = 8.0  # field box: this far around the map's median Gaussian, each axis

    def __post_init__(self) -> None:
        if self.every < 1:
            raise ValueError(f"LanguageTrainerConfig.every must be >= 1, got {self.every}")
        if not 0.0 <= self.min_alpha < 1.0:
            raise ValueError(f"LanguageTrainerConfig.min_alpha must be in [0, 1), got {self.min_alpha}")
        if self.max_pixels < 1 or self.max_per_pixel < 1:
            raise ValueError(
                f"LanguageTrainerConfig.max_pixels and max_per_pixel must be >= 1, got "
                f"{self.max_pixels}, {self.max_per_pixel}"
            )
        if self.half_extent_m <= 0:
            raise ValueError(
                f"LanguageTrainerConfig.half_extent_m must be positive, got {self.half_extent_m}"
            )


@dataclass(frozen=True)
class LanguageStepResult:
    """One language step: splat keyframe used, Huber loss, mean cosine(prediction, target), pixels."""

    step: int
    keyframe: int
    loss: float
    cosine: float
    pixels: int


def in_view(
    means: torch.Tensor, scales: torch.Tensor, viewmat: torch.Tensor, K: torch.Tensor, width: int, height: int
) -> torch.Tensor:
    """Indices (M,) of Gaussians whose 3-sigma footprint may touch the image (in front of the camera).

    means (N, 3) world, scales (N, 3) std-devs, viewmat (4, 4) world-to-camera (OpenCV), K (3, 3).
    """
    cam = means @ viewmat[:3, :3].T + viewmat[:3, 3]
    z = cam[:, 2]
    zs = z.clamp(min=1e-3)
    u = K[0, 0] * cam[:, 0] / zs + K[0, 2]
    v = K[1, 1] * cam[:, 1] / zs + K[1, 2]
    r = 3.0 * scales.max(dim=1).values * K[0, 0] / zs
    keep = (z > 0.05) & (u + r >= 0) & (u - r <= width) & (v + r >= 0) & (v - r <= height)
    return torch.nonzero(keep).squeeze(1)


def field_box(means: torch.Tensor, half_extent_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) (3,) cube of ``half_extent_m`` around the median of means (N, 3)."""
    c = means.median(dim=0).values.double().numpy()
    return c - half_extent_m, c + half_extent_m


class LanguageTrainer:
    """The language field, its optimisers and the crop-pyramid worker of one mapping session.

    lang: robot.yaml ``language`` section (validated); encoder: the :class:`Encoder` whose crop
    embeddings supervise the field; workdir: crop-pyramid cache (``<workdir>/crops``).
    """

    def __init__(
        self,
        lang,
        encoder: Encoder,
        workdir: Path | str,
        config: LanguageTrainerConfig | None = None,
        seed: int = 0,
    ) -> None:
        self.lang = lang
        self.encoder = encoder
        self.config = config or LanguageTrainerConfig()
        self.workdir = Path(workdir)
        self.pyramid = PyramidWorker(encoder, self.workdir / "crops", lang.crop_pyramid)
        self.field: LanguageField | None = None
        self._optimizers: tuple[torch.optim.Optimizer, torch.optim.Optimizer] | None = None
        self._rng = np.random.default_rng(seed)
        self.step_count = 0
        self._trained: dict[int, int] = {}  # language steps per keyframe id
        self.last_result: LanguageStepResult | None = None
        self.lock = threading.Lock()  # guards the field against a concurrent reader (save, query cache)

    def add_keyframe(self, kf_id: int, rgb: np.ndarray) -> None:
        """Queue splat keyframe ``kf_id``'s image rgb (H, W, 3) uint8 (any size with the keyframe's
        field of view, e.g. the native frame) for crop-pyramid embedding; returns at once."""
        self.pyramid.submit(kf_id, rgb)

    def set_field(self, field_: LanguageField) -> None:
        """Use ``field_`` (e.g. loaded from a saved map) and fresh optimisers."""
        if field_.dim != self.encoder.dim:
            raise ValueError(
                f"field dim {field_.dim} != encoder {self.encoder.name!r} dim {self.encoder.dim}"
            )
        with self.lock:
            self.field = field_
            self._optimizers = (
                RowAdam(field_.sparse_parameters(), lr=self.config.lr_tables),
                torch.optim.Adam(field_.dense_parameters(), lr=self.config.lr_mlp),
            )

    def attach(self, splat) -> None:
        """Register :meth:`step` as a co-trainer of the splat Trainer ``splat``."""
        splat.add_co_trainer(self.step, every=self.config.every)

    def step(self, splat) -> LanguageStepResult | None:
        """One language step on the splat Trainer ``splat`` (call with ``splat.lock`` held).

        None when no keyframe has its crop pyramid yet or the map is empty.
        """
        ready = [i for i in self.pyramid.ready_ids() if i in splat.store.keyframes]
        if not ready or len(splat.model) == 0:
            return None
        # Favour the keyframes trained least (new ones start at zero), so views from a new place are
        # learnt soon after they arrive instead of in proportion to their share of all keyframes.
        trained = np.array([self._trained.get(i, 0) for i in ready], float)
        p = 1.0 / (1.0 + trained)
        kf = splat.store.keyframes[ready[int(self._rng.choice(len(ready), p=p / p.sum()))]]
        pyr = self.pyramid.get(kf.id)
        m, c = splat.model, self.config
        with torch.no_grad():
            means, quats = m.means.detach(), m.quats.detach()
            scales, opac = m.scales.detach(), m.opacities.detach()
            if self.field is None:
                lo, hi = field_box(means, c.half_extent_m)
                self.set_field(LanguageField(self.encoder.dim, lo, hi, c.field))
            viewmat = torch.linalg.inv(torch.as_tensor(kf.T_world_cam, dtype=torch.float32))
            K = torch.as_tensor(kf.K, dtype=torch.float32)
            sub = in_view(means, scales, viewmat, K, kf.width, kf.height)
        if sub.numel() == 0:
            return None
        geom = (means[sub], quats[sub], scales[sub], opac[sub])
        w, h = kf.width, kf.height
        n_want = min(c.max_pixels, max(1, int(round(self.lang.pixel_fraction * w * h))))
        # Draw 25% extra candidates: uncovered ones (sky, holes) are dropped after the weights say so.
        pick = torch.from_numpy(self._rng.choice(w * h, min(w * h, n_want + n_want // 4), replace=False))
        pw = pixel_weights(
            *geom, viewmat, K, w, h, pick % w, pick // w,
            max_per_tile=splat.config.max_per_tile, max_per_pixel=c.max_per_pixel,
        )  # fmt: skip
        ok = torch.nonzero((pw.alpha > c.min_alpha) & (pw.depth > 0)).squeeze(1)[:n_want]
        if ok.numel() == 0:
            return None
        rows = torch.full((pick.numel(),), -1, dtype=torch.int64)
        rows[ok] = torch.arange(ok.numel())
        entry = rows[pw.pixel] >= 0
        e_pix, e_w = rows[pw.pixel[entry]], pw.weight[entry]  # e_pix ascending (pixel-major entries)
        used, e_g = distinct_rows(pw.gaussian[entry], sub.numel())
        n_pix = ok.numel()
        u, v, depth = pick[ok] % w, pick[ok] // w, pw.depth[ok]
        crow = torch.zeros(n_pix + 1, dtype=torch.int64)
        crow[1:] = torch.cumsum(torch.bincount(e_pix, minlength=n_pix), 0)
        with warnings.catch_warnings():  # "CSR support is in beta": we use only CSR @ dense and its grad
            warnings.simplefilter("ignore", UserWarning)
            blend = torch.sparse_csr_tensor(crow, e_g, e_w, (n_pix, used.numel()))
        wsum = torch.zeros(n_pix).index_add_(0, e_pix, e_w)
        with self.lock:
            # Composite the hash features of the Gaussians these pixels see (a convex combination
            # after dividing by the kept weight, like the per-Gaussian features a query evaluates).
            feats = torch.sparse.mm(blend, self.field.encode(means[sub[used]])) / wsum[:, None]
            cp = self.lang.crop_pyramid
            frac = float(self._rng.uniform(cp.min_scale, cp.max_scale))
            # Target pixel coordinates in the (possibly larger) pyramid image of the same view.
            uv = torch.stack([(u + 0.5) * (pyr.width / w) - 0.5, (v + 0.5) * (pyr.height / h) - 0.5], dim=1)
            target = pyr.targets(uv, frac)
            world_scale = frac * h / float(kf.K[1, 1]) * depth
            pred = self.field.decode(feats, world_scale)
            loss = F.huber_loss(pred, target, delta=c.huber_delta, reduction="none").sum(-1).mean()
            for opt in self._optimizers:
                opt.zero_grad(set_to_none=True)
            loss.backward()
            for opt in self._optimizers:
                opt.step()
            self.step_count += 1
            self._trained[kf.id] = self._trained.get(kf.id, 0) + 1
            with torch.no_grad():
                cos = F.cosine_similarity(pred, target, dim=-1).mean().item()
        result = LanguageStepResult(self.step_count, kf.id, loss.item(), cos, n_pix)
        self.last_result = result
        return result

    def stop(self) -> None:
        """Stop the crop-pyramid worker (re-raises an error that ended it)."""
        self.pyramid.stop()
