"""Incremental splat training from a stream of posed RGB-D keyframes (LEGS mapping back end).

Each keyframe is written to disk (``<workdir>/keyframes/NNNNNN.rgb.png`` / ``.depth.png``, 16-bit mm)
and read back through a small LRU cache, so RAM holds only the Gaussians and a few images. Adding a
keyframe seeds ``seeds_per_keyframe`` Gaussians where a render of the current map explains it worst
(:mod:`mapping.splat.seeding`). Each training step renders one keyframe, drawn with a bias toward
recent and rarely trained ones, and minimises (1 - l) L1 + l D-SSIM + w_d |depth error| with Adam
(one learning rate per parameter). Every ``densify_every`` steps Gaussians with a large mean
view-space gradient are cloned (small) or split (large), and transparent or huge ones are pruned;
the count never exceeds ``max_gaussians``: at the cap, a keyframe's seeds replace the most
transparent Gaussians, so the map keeps growing into what the robot sees for the first time.
``start()`` trains on a background thread while other threads call
``add_keyframe``/``update_keyframe_poses``; one lock serialises model changes.

Neither call waits for a training step: when the lock is busy (a step takes seconds at 300k Gaussians
on a CPU), the keyframe (already on disk, its id assigned) or the poses wait in an inbox that the
background loop applies before its next step (within 10 ms while paused), or :meth:`Trainer.sync`
/ :meth:`Trainer.stop`; when the lock is free they are applied at once, on the caller's thread, which
then seeds at most the one keyframe it brought (the oldest waiting): a backlog is seeded by the
training thread. (The online mapper calls both from its capture thread: waiting there for steps held
the robot's captures to about 1 Hz while it drove, so consecutive frames lay 0.4 m and tens of
degrees apart; seeding a whole backlog there held them up 10-15 s while a grocery scan turned, and
verification twice found no fresh frame.)
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch

from mapping.splat.losses import depth_loss, photometric_loss, psnr
from mapping.splat.model import GaussianModel, inverse_sigmoid
from mapping.splat.projection import frustum_candidates, quat_to_rotmat
from mapping.splat.rasterize import RasterOutput, rasterize
from mapping.splat.seeding import seed_from_depth, seed_weights


def _default_lrs() -> dict[str, float]:
    # 3DGS defaults (means for a room-sized extent of ~3 m), sh_rest at dc / 20.
    return {
        "means": 5e-4,
        "log_scales": 5e-3,
        "quats": 1e-3,
        "raw_opacities": 5e-2,
        "sh_dc": 2.5e-3,
        "sh_rest": 1.25e-4,
    }


@dataclass
class TrainerConfig:
    """Training hyper-parameters. ``seeds_per_keyframe``, ``max_gaussians`` and ``image_downscale``
    come from robot.yaml ``mapping`` (see :meth:`from_mapping`)."""

    seeds_per_keyframe: int = 500
    # The seed weights come from a render of the map at 1/this of the keyframe's size: on the CPU the
    # full-size render was 74 % of seeding (0.36 of 0.49 s per view at 300k Gaussians), and seeding
    # every new view took the whole training thread while the robot drove.
    seed_render_downscale: int = 4
    max_gaussians: int = 300_000
    image_downscale: int = 1
    lrs: dict[str, float] = field(default_factory=_default_lrs)
    max_sh_degree: int = 3
    sh_degree_every: int = 1000  # raise the active SH degree by one every this many steps
    lambda_dssim: float = 0.2
    depth_weight: float = 0.1
    initial_opacity: float = 0.5
    # 3DGS densifies every 100 steps; at this CPU's 3-5 it/s that is every ~30 s and each densification
    # costs 2-3 dB that 100 steps do not win back (7-Scenes: 23.5 dB at 60 s, 20.5 dB at 600 s).
    # Every 300 steps the map keeps improving (26.6 dB at 240 s, same frames, same machine).
    densify_every: int = 300
    densify_from: int = 100  # first step at which densify/prune runs
    grad_threshold: float = 2e-4  # mean |d loss / d means2d| in NDC units (pixel grad * size / 2)
    split_scale_m: float = 0.05  # Gaussians larger than this split, smaller ones clone
    prune_opacity: float = 0.005
    prune_scale_m: float = 0.5
    max_per_tile: int = 1024  # the native kernel stops per pixel at T < 1e-4, so a high cap is cheap
    cache_size: int = 16
    recent_boost: float = 2.0  # extra sampling weight of the newest keyframe
    recent_window: float = 5.0  # keyframes over which that boost decays (e-folding)

    def __post_init__(self) -> None:
        positive = ("seeds_per_keyframe", "seed_render_downscale", "max_gaussians", "image_downscale")
        positive += ("sh_degree_every",)
        for name in (*positive, "densify_every", "max_per_tile", "cache_size"):
            if getattr(self, name) <= 0:
                raise ValueError(f"TrainerConfig.{name} must be positive, got {getattr(self, name)}")
        if not 0.0 < self.initial_opacity < 1.0:
            raise ValueError(f"TrainerConfig.initial_opacity must be in (0, 1), got {self.initial_opacity}")
        if not 0.0 <= self.lambda_dssim <= 1.0:
            raise ValueError(f"TrainerConfig.lambda_dssim must be in [0, 1], got {self.lambda_dssim}")

    @classmethod
    def from_mapping(cls, mapping, **overrides) -> TrainerConfig:
        """Config from robot.yaml's validated ``mapping`` section plus keyword overrides."""
        base = {
            "seeds_per_keyframe": mapping.seeds_per_keyframe,
            "max_gaussians": mapping.max_gaussians,
            "image_downscale": mapping.image_downscale,
        }
        return cls(**{**base, **overrides})

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Keyframe:
    """One training view: K (3, 3) at training resolution, T_world_cam (4, 4) camera-to-world,
    image files on disk, and how many steps have trained on it."""

    id: int
    K: np.ndarray
    T_world_cam: np.ndarray
    width: int
    height: int
    rgb_path: Path
    depth_path: Path
    steps: int = 0


class KeyframeStore:
    """Keyframe images on disk (RGB png, 16-bit mm depth png) with an LRU cache of decoded images."""

    def __init__(self, folder: Path | str, cache_size: int = 16) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.cache_size = cache_size
        self.keyframes: dict[int, Keyframe] = {}
        self._cache: OrderedDict[int, tuple[np.ndarray, np.ndarray]] = OrderedDict()
        self._cache_lock = threading.Lock()

    def __len__(self) -> int:
        return len(self.keyframes)

    def write(
        self, kf_id: int, rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray
    ) -> Keyframe:
        """Write keyframe ``kf_id``'s images (not yet registered); rgb (H, W, 3) uint8, depth (H, W) m."""
        rgb_path = self.folder / f"{kf_id:06d}.rgb.png"
        depth_path = self.folder / f"{kf_id:06d}.depth.png"
        depth_mm = np.clip(np.round(depth * 1000.0), 0, 65535).astype(np.uint16)
        if not (
            cv2.imwrite(str(rgb_path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
            and cv2.imwrite(str(depth_path), depth_mm)
        ):
            raise OSError(f"could not write keyframe {kf_id} images to {self.folder}")
        kf = Keyframe(
            kf_id,
            K.astype(np.float64),
            T_world_cam.astype(np.float64),
            rgb.shape[1],
            rgb.shape[0],
            rgb_path,
            depth_path,
        )
        return kf

    def register(self, kf: Keyframe) -> None:
        """Make a keyframe whose images exist on disk available for training."""
        if not (kf.rgb_path.is_file() and kf.depth_path.is_file()):
            raise FileNotFoundError(f"keyframe {kf.id}: missing {kf.rgb_path} or {kf.depth_path}")
        self.keyframes[kf.id] = kf

    def images(self, kf_id: int) -> tuple[np.ndarray, np.ndarray]:
        """(rgb (H, W, 3) uint8, depth (H, W) float32 m) of keyframe ``kf_id``, via the cache."""
        with self._cache_lock:
            if kf_id in self._cache:
                self._cache.move_to_end(kf_id)
                return self._cache[kf_id]
        kf = self.keyframes[kf_id]
        bgr = cv2.imread(str(kf.rgb_path), cv2.IMREAD_COLOR)
        depth_mm = cv2.imread(str(kf.depth_path), cv2.IMREAD_UNCHANGED)
        if bgr is None or depth_mm is None or depth_mm.dtype != np.uint16:
            raise OSError(f"keyframe {kf_id}: unreadable {kf.rgb_path} or {kf.depth_path}")
        pair = (cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth_mm.astype(np.float32) / 1000.0)
        with self._cache_lock:
            self._cache[kf_id] = pair
            while len(self._cache) > self.cache_size:
                self._cache.popitem(last=False)
        return pair

    @property
    def cached_ids(self) -> list[int]:
        with self._cache_lock:
            return list(self._cache)


@dataclass(frozen=True)
class StepResult:
    """One training step: keyframe trained on, total loss, PSNR of that view (dB), Gaussian count."""

    step: int
    keyframe: int
    loss: float
    psnr: float
    num_gaussians: int


def downscale_frame(
    rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, factor: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Area-resize rgb, nearest-subsample depth (no mixing of invalid pixels), scale K (pixel centres)."""
    if factor == 1:
        return rgb, depth, K
    h, w = depth.shape
    size = (w // factor, h // factor)
    rgb = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
    depth = np.ascontiguousarray(depth[::factor, ::factor][: size[1], : size[0]])
    s = 1.0 / factor
    K2 = np.array(
        [[K[0, 0] * s, 0, (K[0, 2] + 0.5) * s - 0.5], [0, K[1, 1] * s, (K[1, 2] + 0.5) * s - 0.5], [0, 0, 1]]
    )
    return rgb, depth, K2


class Trainer:
    """Online 3DGS trainer; ``workdir`` holds the keyframe images (created if missing)."""

    def __init__(self, config: TrainerConfig, workdir: Path | str, seed: int = 0) -> None:
        self.config = config
        self.workdir = Path(workdir)
        self.store = KeyframeStore(self.workdir / "keyframes", config.cache_size)
        self.model = GaussianModel(config.lrs, config.max_sh_degree)
        self.step_count = 0
        self.lock = threading.RLock()
        self._rng = np.random.default_rng(seed)
        self.next_id = 0
        self.reset_densify_stats()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self.last_result: StepResult | None = None
        self._co_trainers: list[tuple[Callable[[Trainer], object], int]] = []
        self.duty_cycle = 1.0  # share of wall time the background loop computes, in (0, 1]
        self.co_trainer_repeat = 1  # steps per co-trainer turn (raised while the splat has little new)
        self._holds = 0  # paused() callers: the background loop takes no new step while > 0
        self._holds_lock = threading.Lock()
        # Keyframes (with their downscaled images, for seeding) and poses that arrived while the lock
        # was busy, applied in arrival order under the lock (_apply_inbox).
        self._inbox_lock = threading.Lock()
        self._inbox_keyframes: list[tuple[Keyframe, np.ndarray, np.ndarray]] = []
        self._inbox_poses: dict[int, np.ndarray] = {}
        # Registered keyframes not seeded yet, oldest first (under ``lock``); a step seeds them all.
        self._unseeded: list[tuple[Keyframe, np.ndarray, np.ndarray]] = []

    def add_co_trainer(self, fn: Callable[[Trainer], object], every: int) -> None:
        """Call ``fn(self)`` under the lock after every ``every``-th background step (language field)."""
        if every < 1:
            raise ValueError(f"co-trainer 'every' must be >= 1, got {every}")
        self._co_trainers.append((fn, every))

    # Keyframes ---------------------------------------------------------------------------------
    def add_keyframe(self, rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray) -> int:
        """Store a posed RGB-D keyframe and seed Gaussians from it; returns its id. Registered and
        seeded before returning when the lock is free, else by the next step (see the module docstring).

        rgb (H, W, 3) uint8 RGB, depth (H, W) float32 metres (0 = invalid), K (3, 3), T_world_cam (4, 4)
        at native resolution; images are downscaled by ``config.image_downscale`` for training.
        """
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
        if depth.shape != rgb.shape[:2]:
            raise ValueError(f"depth must be (H, W) = {rgb.shape[:2]}, got {depth.shape}")
        if np.asarray(K).shape != (3, 3) or np.asarray(T_world_cam).shape != (4, 4):
            raise ValueError("K must be (3, 3) and T_world_cam (4, 4)")
        rgb, depth, K = downscale_frame(
            rgb, depth.astype(np.float32), np.asarray(K, float), self.config.image_downscale
        )
        with self._inbox_lock:
            kf_id = self.next_id
            self.next_id += 1
        kf = self.store.write(kf_id, rgb, depth, K, np.asarray(T_world_cam, float))  # disk I/O unlocked
        with self._inbox_lock:
            self._inbox_keyframes.append((kf, rgb, depth))
        self._try_apply_inbox(seed_limit=1)
        return kf_id

    def _try_apply_inbox(self, seed_limit: int) -> None:
        """Apply the inbox now if the lock is free, seeding at most ``seed_limit`` keyframes here;
        otherwise the lock's holder or the next step will. Seeding its own keyframe (a render of the
        map) on the caller's thread is the online mapper's back-pressure (with all seeding moved to
        the training thread, a dining mission integrated 2x the captures and keyframes, its
        crop-pyramid queue grew to 104 keyframes and its queries took 17 s)."""
        if self.lock.acquire(blocking=False):
            try:
                self._apply_inbox(seed_limit)
            finally:
                self.lock.release()

    @property
    def pending_keyframes(self) -> int:
        """Keyframes added but not seeded yet (in the inbox or registered and waiting)."""
        with self._inbox_lock:
            return len(self._inbox_keyframes) + len(self._unseeded)

    def _apply_inbox(self, seed_limit: int | None = None) -> None:
        """Register the keyframes that waited, set the poses that waited, then seed the oldest
        ``seed_limit`` unseeded keyframes (None: all) at their current poses (caller holds the lock)."""
        with self._inbox_lock:  # registered at once: update_keyframe_poses must always know them
            keyframes, self._inbox_keyframes = self._inbox_keyframes, []
            poses, self._inbox_poses = self._inbox_poses, {}
            for kf, _, _ in keyframes:
                self.store.register(kf)
            self._unseeded.extend(keyframes)
            n = len(self._unseeded) if seed_limit is None else min(seed_limit, len(self._unseeded))
            todo, self._unseeded = self._unseeded[:n], self._unseeded[n:]
        for kf_id, T in poses.items():
            self.store.keyframes[kf_id].T_world_cam = T
        for kf, rgb, depth in todo:
            self._seed(kf, rgb, depth)

    def sync(self) -> None:
        """Apply what waits in the inbox now (before reading the keyframes for a save or an evaluation:
        every id :meth:`add_keyframe` returned is then in ``store``)."""
        with self.lock:
            self._apply_inbox()

    def _seed(self, kf: Keyframe, rgb: np.ndarray, depth: np.ndarray) -> int:
        """Seed up to ``seeds_per_keyframe`` Gaussians where the map explains ``kf`` worst. Past the cap
        they take the rows of the most transparent ones: a map that stopped growing at the cap left
        everything seen afterwards unmapped (a kitchen mission's last 852 of 1,452 keyframes seeded
        nothing, and its occupancy grid never saw that floor). Returns the number seeded."""
        n = min(self.config.seeds_per_keyframe, self.config.max_gaussians)
        weights = None
        if len(self.model) > 0:
            # Render at 1/f size (K scaled: low-res pixel i covers full-size pixels [i f, (i + 1) f)),
            # then repeat each pixel f x f and crop to the keyframe's size.
            f, (h, w) = self.config.seed_render_downscale, depth.shape
            K_low = np.array(kf.K, dtype=np.float64)
            K_low[:2] /= f
            with torch.no_grad():
                out = self.render(kf.T_world_cam, K_low, -(-w // f), -(-h // f))

            def full(a: torch.Tensor) -> np.ndarray:
                return np.repeat(np.repeat(a.numpy(), f, axis=0), f, axis=1)[:h, :w]

            weights = seed_weights(
                depth, rgb, full(out.alpha), full(out.depth), full(out.features.clamp(0, 1))
            )
        seeds = seed_from_depth(rgb, depth, kf.K, kf.T_world_cam, n, self._rng, weights)
        rows = self.model.new_rows(
            torch.from_numpy(seeds.points), torch.from_numpy(seeds.scales), torch.from_numpy(seeds.rgb),
            self.config.initial_opacity,
        )  # fmt: skip
        m = len(seeds.points)
        over = max(0, len(self.model) + m - self.config.max_gaussians)
        if over:
            ids = torch.topk(self.model.opacities.detach(), over, largest=False).indices
            self.model.overwrite(ids, {name: r[:over] for name, r in rows.items()})
            self._grad_sum[ids] = 0.0
            self._grad_count[ids] = 0.0
        if m > over:
            self.model.append({name: r[over:] for name, r in rows.items()})
            self._grow_densify_stats(m - over)
        return m

    def update_keyframe_poses(self, poses: dict[int, np.ndarray]) -> None:
        """Replace keyframe poses (camera-to-world 4x4), e.g. after bundle adjustment; all or none.
        Applied at once when the lock is free, else by the next step (see the module docstring)."""
        new = {kf_id: np.asarray(T, dtype=np.float64) for kf_id, T in poses.items()}
        bad = sorted(kf_id for kf_id, T in new.items() if T.shape != (4, 4))
        if bad:
            raise ValueError(f"update_keyframe_poses: poses of keyframes {bad} are not 4x4")
        with self._inbox_lock:
            known = set(self.store.keyframes) | {kf.id for kf, _, _ in self._inbox_keyframes}
            unknown = sorted(set(new) - known)
            if unknown:
                raise KeyError(f"update_keyframe_poses: unknown keyframe ids {unknown}")
            self._inbox_poses.update(new)
        self._try_apply_inbox(seed_limit=0)

    def sample_keyframe(self) -> int:
        """Draw a keyframe id: weight (1 + boost * exp(-age / window)) / sqrt(1 + steps trained)."""
        kfs = sorted(self.store.keyframes.values(), key=lambda k: k.id)
        if not kfs:
            raise RuntimeError("no keyframes to train on; call add_keyframe first")
        age = np.arange(len(kfs))[::-1].astype(np.float64)
        steps = np.array([k.steps for k in kfs], dtype=np.float64)
        w = (1.0 + self.config.recent_boost * np.exp(-age / self.config.recent_window)) / np.sqrt(1.0 + steps)
        return kfs[int(self._rng.choice(len(kfs), p=w / w.sum()))].id

    # Rendering and training ----------------------------------------------------------------------
    def render(self, T_world_cam: np.ndarray, K: np.ndarray, width: int, height: int) -> RasterOutput:
        """Render the map from camera-to-world pose T_world_cam (4, 4) with intrinsics K (3, 3).
        ``meta.means2d`` and ``meta.radii`` have a row per Gaussian of :meth:`render_rows`."""
        return self.render_rows(T_world_cam, K, width, height)[0]

    def render_rows(
        self, T_world_cam: np.ndarray, K: np.ndarray, width: int, height: int
    ) -> tuple[RasterOutput, torch.Tensor]:
        """:meth:`render` and the ids (M,) int64 of the Gaussians rasterized, the frustum's candidates
        (:func:`frustum_candidates`: the others would be culled). Only those are activated and
        coloured: at 300k Gaussians a view sees a tenth, and a training step's forward and backward
        took 1.0 s over all of them, 0.2 s over the candidates (1 thread)."""
        T = torch.as_tensor(T_world_cam, dtype=torch.float32)
        viewmat, Kt, m = torch.linalg.inv(T), torch.as_tensor(K, dtype=torch.float32), self.model
        with torch.no_grad():
            ids = frustum_candidates(m.means, m.scales, m.opacities, viewmat, Kt, width, height)
        out = rasterize(
            *m.render_inputs(T[:3, 3], ids), viewmat, Kt, width, height, max_per_tile=self.config.max_per_tile
        )  # fmt: skip
        return out, ids

    def step(self) -> StepResult:
        """One optimisation step on a sampled keyframe (densify/prune when the schedule says so)."""
        with self.lock:
            self._apply_inbox()
            if len(self.model) == 0:
                raise RuntimeError("the map has no Gaussians; add a keyframe with valid depth first")
            kf = self.store.keyframes[self.sample_keyframe()]
            rgb_np, depth_np = self.store.images(kf.id)
            gt = torch.from_numpy(rgb_np).float() / 255.0
            gt_depth = torch.from_numpy(depth_np)
            c = self.config
            self.model.active_sh_degree = min(c.max_sh_degree, self.step_count // c.sh_degree_every)
            out, ids = self.render_rows(kf.T_world_cam, kf.K, kf.width, kf.height)
            loss = photometric_loss(out.features, gt, c.lambda_dssim)
            if c.depth_weight > 0:
                loss = loss + c.depth_weight * depth_loss(out.depth, gt_depth)
            loss.backward()
            self._accumulate(out, ids, kf.width, kf.height)
            self.model.optimizer.step()
            self.model.optimizer.zero_grad(set_to_none=True)
            self.model.normalize_quats()
            self.step_count += 1
            kf.steps += 1
            if self.step_count >= c.densify_from and self.step_count % c.densify_every == 0:
                self.densify_and_prune()
            result = StepResult(self.step_count, kf.id, loss.item(), psnr(out.features, gt), len(self.model))
            self.last_result = result
            return result

    def train(self, steps: int) -> list[StepResult]:
        return [self.step() for _ in range(steps)]

    @torch.no_grad()
    def evaluate_psnr(self, kf_ids: list[int] | None = None) -> float:
        """Mean training-view PSNR (dB) over ``kf_ids`` (default: all keyframes)."""
        with self.lock:
            ids = sorted(self.store.keyframes) if kf_ids is None else kf_ids
            values = []
            for i in ids:
                kf = self.store.keyframes[i]
                rgb, _ = self.store.images(i)
                out = self.render(kf.T_world_cam, kf.K, kf.width, kf.height)
                values.append(psnr(out.features, torch.from_numpy(rgb).float() / 255.0))
            return float(np.mean(values))

    # Densification -------------------------------------------------------------------------------
    def reset_densify_stats(self) -> None:
        n = len(self.model)
        self._grad_sum = torch.zeros(n)
        self._grad_count = torch.zeros(n)

    def _grow_densify_stats(self, m: int) -> None:
        self._grad_sum = torch.cat([self._grad_sum, torch.zeros(m)])
        self._grad_count = torch.cat([self._grad_count, torch.zeros(m)])

    def _accumulate(self, out: RasterOutput, ids: torch.Tensor, width: int, height: int) -> None:
        """Add the view-space gradient norms of ``out`` (rows: Gaussians ``ids``) to the densify stats."""
        g = out.meta.means2d.grad
        if g is None:
            return
        vis = out.meta.radii > 0
        ndc = g[vis] * torch.tensor([width / 2.0, height / 2.0])
        self._grad_sum[ids[vis]] += ndc.norm(dim=-1)
        self._grad_count[ids[vis]] += 1

    @torch.no_grad()
    def densify_and_prune(self) -> tuple[int, int]:
        """Clone/split high-gradient Gaussians (within the cap), then prune.

        Returns (rows added, rows removed); split parents count as removed.
        """
        with self.lock:
            c, m = self.config, self.model
            n0 = len(m)
            mean_grad = self._grad_sum / self._grad_count.clamp(min=1)
            candidates = torch.nonzero(mean_grad >= c.grad_threshold).squeeze(1)
            room = max(0, c.max_gaussians - n0)
            if candidates.numel() > room:  # keep the strongest gradients under the cap
                candidates = candidates[torch.argsort(mean_grad[candidates], descending=True)[:room]]
            big = m.scales[candidates].max(dim=1).values > c.split_scale_m
            split, clone = candidates[big], candidates[~big]
            # Two overlapping copies of opacity o' = 1 - sqrt(1 - o) composite to the original o, so the
            # render does not jump at each densification (Rota Bulo et al. 2024, "Revising Densification").
            o = m.opacities[candidates]
            m.params["raw_opacities"][candidates] = inverse_sigmoid(
                (1.0 - torch.sqrt(1.0 - o)).clamp(1e-6, 1 - 1e-6)
            )
            raw = {name: t.detach() for name, t in m.params.items()}
            added = 0
            if clone.numel():
                m.append({name: t[clone] for name, t in raw.items()})
                added += clone.numel()
            if split.numel():
                # Two children sampled from the parent's Gaussian, 1.6x smaller (3DGS); parent removed.
                rows = {name: t[split].repeat_interleave(2, dim=0) for name, t in raw.items()}
                scales = torch.exp(rows["log_scales"])
                rot = quat_to_rotmat(rows["quats"])
                offset = torch.einsum("nij,nj->ni", rot, torch.randn_like(scales) * scales)
                rows["means"] = rows["means"] + offset
                rows["log_scales"] = rows["log_scales"] - math.log(1.6)
                m.append(rows)
                added += 2 * split.numel()
            keep = torch.ones(len(m), dtype=torch.bool)
            keep[split] = False
            keep &= m.opacities >= c.prune_opacity
            keep &= m.scales.max(dim=1).values <= c.prune_scale_m
            removed = int((~keep).sum())  # includes the split parents
            m.keep(keep)
            self.reset_densify_stats()
            return added, removed

    # Background thread ---------------------------------------------------------------------------
    def start(self) -> None:
        """Train on a background thread until :meth:`stop` (idles while the map is empty)."""
        if self._thread is not None:
            raise RuntimeError("trainer is already running")
        self._stop.clear()
        self._error = None
        self._thread = threading.Thread(target=self._run, name="splat-trainer", daemon=True)
        self._thread.start()

    @contextlib.contextmanager
    def paused(self) -> Iterator[None]:
        """The background loop starts no new step (nor co-trainer turn) while inside; the step under
        way finishes. For work on the critical path that needs the CPU (a map query while the robot
        waits for its answer). Nests; training resumes when the last caller leaves."""
        with self._holds_lock:
            self._holds += 1
        try:
            yield
        finally:
            with self._holds_lock:
                self._holds -= 1

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                if self.pending_keyframes or self._inbox_poses:  # what arrived during the last turn
                    self.sync()
                if len(self.model) == 0 or self._holds > 0:
                    self._stop.wait(0.01)
                    continue
                t0 = time.perf_counter()
                self.step()
                for fn, every in self._co_trainers:
                    if self.step_count % every == 0:
                        for _ in range(max(1, self.co_trainer_repeat)):
                            if self._holds > 0:
                                break
                            with self.lock:
                                fn(self)
                busy = time.perf_counter() - t0
                # Idle so that computing takes at most duty_cycle of the wall time.
                self._stop.wait(max(0.001, busy * (1.0 - self.duty_cycle) / self.duty_cycle))
        except BaseException as exc:  # surfaced by stop(); a dead trainer must not fail silently
            self._error = exc

    def stop(self) -> None:
        """Stop the background thread; re-raises an error that ended it."""
        if self._thread is None:
            return
        self._stop.set()
        self._thread.join()
        self._thread = None
        if self._error is not None:
            raise RuntimeError("background training failed") from self._error
        self.sync()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()
