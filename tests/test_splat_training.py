"""Gaussian model, seeding, training, densify/prune, and map persistence (synthetic scenes, 80x60)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import torch

from mapping import map_io
from mapping.splat.losses import depth_loss, photometric_loss, psnr, ssim
from mapping.splat.model import GaussianModel, eval_sh, rgb_to_sh_dc
from mapping.splat.rasterize import rasterize
from mapping.splat.seeding import seed_from_depth, seed_weights
from mapping.splat.trainer import Trainer, TrainerConfig

W, H = 80, 60
K = np.array([[60.0, 0.0, 40.0], [0.0, 60.0, 30.0], [0.0, 0.0, 1.0]])
WALL_Z = 2.0


def wall_view(tx: float, ty: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A textured wall at world z = 2 m seen by a camera at (tx, ty, 0) looking along +z.

    Returns rgb (H, W, 3) uint8, depth (H, W) float32 m, T_world_cam (4, 4)."""
    u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    x = tx + (u - K[0, 2]) / K[0, 0] * WALL_Z
    y = ty + (v - K[1, 2]) / K[1, 1] * WALL_Z
    tex = np.stack(
        [0.5 + 0.4 * np.sin(4 * x), 0.5 + 0.4 * np.cos(3 * y), 0.5 + 0.3 * np.sin(2 * (x + y))], -1
    )
    T = np.eye(4)
    T[:2, 3] = tx, ty
    return (tex * 255).round().astype(np.uint8), np.full((H, W), WALL_Z, np.float32), T


POSES = [(-0.2, 0.0), (0.0, 0.0), (0.2, 0.0), (0.0, 0.1)]


def make_trainer(tmp_path, n_views: int = 3, **overrides) -> Trainer:
    cfg = TrainerConfig(
        **{"seeds_per_keyframe": 200, "max_gaussians": 5000, "max_per_tile": 256, **overrides}
    )
    trainer = Trainer(cfg, tmp_path / "work")
    for tx, ty in POSES[:n_views]:
        trainer.add_keyframe(*wall_view(tx, ty)[:2], K, wall_view(tx, ty)[2])
    return trainer


# Model --------------------------------------------------------------------------------------------
def test_sh_degree0_renders_dc_colour_and_higher_degrees_depend_on_view():
    rgb = torch.tensor([[0.2, 0.5, 0.9]])
    sh = torch.zeros(1, 16, 3)
    sh[:, 0] = rgb_to_sh_dc(rgb)
    d = torch.tensor([[0.0, 0.0, 1.0]])
    assert torch.allclose(eval_sh(0, sh, d) + 0.5, rgb, atol=1e-6)
    sh[:, 2] = 1.0  # degree-1 z coefficient
    assert not torch.allclose(eval_sh(1, sh, d), eval_sh(1, sh, -d))
    assert torch.allclose(eval_sh(0, sh, d), eval_sh(0, sh, -d))
    with pytest.raises(ValueError, match="degree"):
        eval_sh(4, sh, d)


def test_model_append_and_keep_keep_adam_state_aligned():
    model = GaussianModel(TrainerConfig().lrs)
    model.append(model.new_rows(torch.rand(5, 3), torch.full((5,), 0.02), torch.rand(5, 3), 0.5))
    (model.means.sum() + model.opacities.sum()).backward()
    model.optimizer.step()
    before = model.optimizer.state[model.params["means"]]["exp_avg"].clone()
    model.append(model.new_rows(torch.rand(2, 3), torch.full((2,), 0.02), torch.rand(2, 3), 0.5))
    state = model.optimizer.state[model.params["means"]]
    assert state["exp_avg"].shape == (7, 3) and torch.equal(state["exp_avg"][:5], before)
    assert torch.all(state["exp_avg"][5:] == 0)
    opac = model.opacities.detach().clone()
    mask = torch.tensor([True, False, True, True, False, True, False])
    model.keep(mask)
    assert len(model) == 4
    assert torch.equal(model.optimizer.state[model.params["means"]]["exp_avg"][:3], before[[0, 2, 3]])
    assert model.optimizer.param_groups[0]["params"][0] is model.params["means"]
    assert torch.equal(model.opacities.detach(), opac[mask])


def test_load_tensors_never_keeps_moments_of_another_row_count():
    """Tensors without Adam moments reset them (stale ones of another size made the fused Adam read
    out of bounds: a segfault); saved moments of the wrong shape are refused, naming the tensor."""
    from mapping.splat.model import PARAM_NAMES

    model = GaussianModel(TrainerConfig().lrs)
    model.append(model.new_rows(torch.rand(5, 3), torch.full((5,), 0.02), torch.rand(5, 3), 0.5))
    (model.means.sum() + model.opacities.sum()).backward()
    model.optimizer.step()
    bigger = {n: torch.cat([model.params[n].detach()] * 3) for n in PARAM_NAMES}
    model.load_tensors(bigger)
    assert len(model) == 15 and not model.optimizer.state.get(model.params["means"])
    (model.means.sum() + model.opacities.sum()).backward()
    model.optimizer.step()  # fresh moments of 15 rows
    assert model.optimizer.state[model.params["means"]]["exp_avg"].shape == (15, 3)
    saved = model.tensors()
    saved["adam.means.exp_avg"] = saved["adam.means.exp_avg"][:4]
    with pytest.raises(ValueError, match=r"adam\.means\.exp_avg has shape \(4, 3\), expected \(15, 3\)"):
        model.load_tensors(saved)


# Losses -------------------------------------------------------------------------------------------
def test_losses():
    img = torch.rand(30, 40, 3)
    assert abs(float(ssim(img, img)) - 1.0) < 1e-5
    assert float(photometric_loss(img, img)) < 1e-5
    assert float(photometric_loss(img, torch.rand(30, 40, 3))) > 0.1
    gt_depth = torch.tensor([[2.0, 0.0], [1.0, 3.0]])
    assert abs(float(depth_loss(torch.ones(2, 2), gt_depth)) - (1 + 0 + 2) / 3) < 1e-6
    assert abs(psnr(torch.full((2, 2, 3), 0.1), torch.zeros(2, 2, 3)) - 20.0) < 1e-4


# Seeding ------------------------------------------------------------------------------------------
def test_seeds_lie_on_the_depth_surface_and_avoid_explained_pixels():
    rgb, depth, T = wall_view(0.3, -0.1)
    depth[:10] = 0.0  # invalid rows
    rng = np.random.default_rng(0)
    seeds = seed_from_depth(rgb, depth, K, T, 500, rng)
    assert seeds.points.shape == (500, 3) and seeds.scales.shape == (500,)
    assert np.allclose(seeds.points[:, 2], WALL_Z, atol=1e-9)
    assert np.all(seeds.pixels[:, 1] >= 10)
    # Pixel (u, v) deprojects to the wall point seen through its centre.
    u, v = seeds.pixels[0]
    assert np.allclose(seeds.points[0, :2], [0.3 + (u + 0.5 - 40) / 60 * 2, -0.1 + (v + 0.5 - 30) / 60 * 2])
    assert np.allclose(seeds.rgb[0], rgb[v, u] / 255.0)
    # The map already explains the left half: seeds concentrate on the right half.
    alpha = np.zeros((H, W))
    alpha[:, : W // 2] = 1.0
    weights = seed_weights(
        depth, rgb, alpha, np.where(alpha > 0, depth, 0.0), np.where(alpha[..., None] > 0, rgb / 255.0, 0)
    )
    seeds = seed_from_depth(rgb, depth, K, T, 500, rng, weights)
    assert len(seeds.points) == 500
    assert np.mean(seeds.pixels[:, 0] >= W // 2) > 0.9
    few = seed_from_depth(rgb, np.where(np.arange(W) < 3, depth, 0).astype(np.float32), K, T, 500, rng)
    assert len(few.points) == 3 * (H - 10)  # fewer valid pixels than asked: all of them


def test_trainer_seeds_per_keyframe_and_respects_cap(tmp_path, robot_cfg):
    cfg = TrainerConfig.from_mapping(robot_cfg.mapping, image_downscale=1, max_gaussians=700)
    assert cfg.seeds_per_keyframe == robot_cfg.mapping.seeds_per_keyframe == 500
    trainer = Trainer(cfg, tmp_path)
    for tx, ty in POSES[:2]:
        rgb, depth, T = wall_view(tx, ty)
        trainer.add_keyframe(rgb, depth, K, T)
    # At the cap the second view's 500 seeds all go in and replace 300 of the first view's.
    assert len(trainer.model) == 700
    with pytest.raises(ValueError, match="rgb"):
        trainer.add_keyframe(np.zeros((H, W), np.uint8), depth, K, T)


def test_at_the_cap_seeds_replace_the_most_transparent_gaussians(tmp_path):
    """A map at the cap keeps growing into new views (a kitchen mission's last 852 of 1,452 keyframes
    seeded nothing before): each new seed takes the place of the lowest-opacity Gaussian."""
    trainer = Trainer(TrainerConfig(seeds_per_keyframe=200, max_gaussians=300, max_per_tile=256), tmp_path)
    trainer.add_keyframe(*wall_view(0.0, 0.0)[:2], K, wall_view(0.0, 0.0)[2])
    trainer.add_keyframe(*wall_view(0.4, 0.0)[:2], K, wall_view(0.4, 0.0)[2])
    assert len(trainer.model) == 300
    with torch.no_grad():  # 120 nearly transparent, the rest opaque
        raw = trainer.model.params["raw_opacities"]
        raw[:] = 3.0
        raw[torch.arange(0, 240, 2)] = -4.0
    trainer.step()  # densify statistics and optimizer state exist and must follow the rows
    opacity = trainer.model.opacities.detach()
    assert int((opacity < 0.5).sum()) == 120
    opaque = trainer.model.means.detach()[opacity > 0.5].clone()
    rgb, depth, T = wall_view(-0.4, 0.0)
    trainer.add_keyframe(rgb, depth, K, T)
    assert len(trainer.model) == 300
    means = trainer.model.means.detach()
    assert len(trainer._grad_sum) == len(trainer._grad_count) == 300
    # The 200 seeds took the rows of the 120 transparent + the 80 least opaque of the rest; the other
    # 100 are untouched, their Adam moments too; the seeds' moments and densify statistics start at 0.
    opacity = trainer.model.opacities.detach()
    fresh = torch.isclose(opacity, torch.tensor(trainer.config.initial_opacity))
    assert int(fresh.sum()) == 200 and (opacity[~fresh] > 0.5).all()
    assert torch.isin(means[~fresh], opaque).all(dim=1).all()
    state = trainer.model.optimizer.state[trainer.model.params["means"]]
    assert not state["exp_avg"][fresh].any() and state["exp_avg"][~fresh].any()
    assert not trainer._grad_count[fresh].any()
    trainer.step()  # still consistent


def test_trainer_seeds_a_new_view_where_the_map_does_not_explain_it(tmp_path):
    """The seed weights come from a render at 1/4 size: the second view, shifted 0.4 m right of the
    first (which the map now explains), still gets its seeds mostly in its new right part."""
    trainer = Trainer(TrainerConfig(seeds_per_keyframe=200, max_gaussians=5000, max_per_tile=256), tmp_path)
    assert trainer.config.seed_render_downscale == 4
    trainer.add_keyframe(*wall_view(0.0, 0.0)[:2], K, wall_view(0.0, 0.0)[2])
    trainer.train(30)  # the seeds of view 1 grow into a covering map
    n0 = len(trainer.model)
    rgb, depth, T = wall_view(0.4, 0.0)
    trainer.add_keyframe(rgb, depth, K, T)
    new = trainer.model.means[n0:].detach().numpy()
    assert len(new) == 200
    # View 2 sees wall x in [-0.93, 1.73]; view 1 saw [-1.33, 1.33] (W = 80 px, fx = 60, at 2 m).
    # That part is 15 % of view 2's pixels; measured 0.54-0.57 of the seeds over three RNG seeds (0.44-0.48
    # with the full-size render).
    assert np.mean(new[:, 0] > 1.33) > 0.35


# Training -----------------------------------------------------------------------------------------
def test_a_render_over_the_frustum_candidates_equals_one_over_every_gaussian(tmp_path):
    # The trainer renders only the Gaussians that may reach the view; those behind the camera and off
    # to the side must change nothing: same image, same gradients, none for the others.
    trainer = make_trainer(tmp_path, n_views=2)
    m = trainer.model
    m.active_sh_degree = 3
    with torch.no_grad():
        m.params["sh_rest"].normal_(0.0, 0.1)
    n_seen = len(m)
    behind = m.new_rows(torch.tensor([[0.0, 0.0, -1.0], [5.0, 0.0, 2.0]]), torch.full((2,), 0.05),
                        torch.rand(2, 3), 0.9)  # fmt: skip
    m.append(behind)
    trainer.reset_densify_stats()
    rgb, _, T = wall_view(0.1, 0.0)
    gt = torch.from_numpy(rgb).float() / 255.0

    out, ids = trainer.render_rows(T, K, W, H)
    assert set(ids.tolist()) <= set(range(n_seen)) and len(ids) > 0.9 * n_seen  # the two are left out
    photometric_loss(out.features, gt, 0.2).backward()
    mine = {name: t.grad.clone() for name, t in m.params.items()}
    m.optimizer.zero_grad(set_to_none=True)

    Tt, Kt = torch.as_tensor(T, dtype=torch.float32), torch.as_tensor(K, dtype=torch.float32)
    every = m.render_inputs(Tt[:3, 3], torch.arange(len(m)))
    ref = rasterize(*every, torch.linalg.inv(Tt), Kt, W, H, max_per_tile=trainer.config.max_per_tile)
    photometric_loss(ref.features, gt, 0.2).backward()
    assert torch.allclose(out.features, ref.features, atol=1e-6)
    assert torch.allclose(out.depth, ref.depth, atol=1e-5)
    for name, t in m.params.items():
        assert torch.allclose(mine[name], t.grad, atol=1e-7), name
        assert not mine[name][n_seen:].any(), name
    # densify statistics land on the right rows
    trainer._accumulate(out, ids, W, H)
    assert (
        trainer._grad_count[ids[out.meta.radii > 0]].eq(1).all() and trainer._grad_count[n_seen:].eq(0).all()
    )


def test_training_raises_psnr_and_densify_runs(tmp_path):
    trainer = make_trainer(tmp_path, densify_every=50, densify_from=50)
    before, n0 = trainer.evaluate_psnr(), len(trainer.model)
    results = trainer.train(80)
    after = trainer.evaluate_psnr()
    assert after > before + 5.0, (before, after)
    assert results[-1].step == 80 and all(np.isfinite(r.loss) for r in results)
    assert results[48].num_gaussians == n0 and results[49].num_gaussians != n0  # densified at step 50
    steps = [kf.steps for kf in trainer.store.keyframes.values()]
    assert sum(steps) == 80 and min(steps) > 0


def test_densify_and_prune_change_count_within_cap(tmp_path):
    trainer = make_trainer(tmp_path, n_views=1, max_gaussians=260, grad_threshold=0.0, densify_from=10**6)
    trainer.step()
    with torch.no_grad():
        trainer.model.params["raw_opacities"][:5] = -20.0  # transparent: must be pruned
        trainer.model.params["log_scales"][5:7] = np.log(2.0)  # huge: must be pruned
    added, removed = trainer.densify_and_prune()
    assert added > 0 and removed >= 7
    assert len(trainer.model) == 200 + added - removed <= 260
    assert float(trainer.model.opacities.detach().min()) >= trainer.config.prune_opacity
    assert float(trainer.model.scales.detach().max()) <= trainer.config.prune_scale_m
    trainer.step()  # optimizer state still matches the parameters


def test_keyframe_store_lru_sampling_and_pose_updates(tmp_path):
    trainer = make_trainer(tmp_path, n_views=4, cache_size=2)
    rgb, depth, _ = wall_view(*POSES[1])
    got_rgb, got_depth = trainer.store.images(1)
    assert np.array_equal(got_rgb, rgb) and np.allclose(got_depth, depth, atol=5e-4)
    trainer.store.images(2)
    trainer.store.images(3)
    assert trainer.store.cached_ids == [2, 3]
    assert (tmp_path / "work" / "keyframes" / "000000.depth.png").is_file()
    for kf in trainer.store.keyframes.values():
        kf.steps = 0 if kf.id in (0, 3) else 50
    draws = np.bincount([trainer.sample_keyframe() for _ in range(2000)], minlength=4)
    assert draws[3] > draws[0] > max(draws[1], draws[2])  # recent, then under-trained
    T = np.eye(4)
    T[0, 3] = 0.05
    trainer.update_keyframe_poses({2: T})
    assert np.array_equal(trainer.store.keyframes[2].T_world_cam, T)
    with pytest.raises(KeyError, match="99"):
        trainer.update_keyframe_poses({99: T})
    with pytest.raises(ValueError, match="4x4"):
        trainer.update_keyframe_poses({1: T, 2: np.eye(3)})
    assert np.array_equal(trainer.store.keyframes[1].T_world_cam, wall_view(*POSES[1])[2])  # all or none


def test_background_training_while_keyframes_arrive(tmp_path):
    trainer = make_trainer(tmp_path, n_views=1, densify_from=10**6)
    trainer.start()
    try:
        for tx, ty in POSES[1:]:
            time.sleep(0.5)
            rgb, depth, T = wall_view(tx, ty)
            trainer.add_keyframe(rgb, depth, K, T)
            trainer.update_keyframe_poses({0: wall_view(*POSES[0])[2]})
        deadline = time.monotonic() + 20.0
        while (3 not in trainer.store.keyframes or trainer.store.keyframes[3].steps == 0) and (
            time.monotonic() < deadline
        ):
            time.sleep(0.05)
        assert trainer.running
    finally:
        trainer.stop()
    assert not trainer.running
    assert len(trainer.store) == 4 and len(trainer.model) == 800
    assert trainer.store.keyframes[3].steps > 0 and trainer.step_count > 4


def test_keyframes_and_poses_never_wait_for_a_training_step(tmp_path):
    # A step holds the lock for seconds on a big map; the capture thread must not wait for it.
    trainer = make_trainer(tmp_path, n_views=1)
    n0 = len(trainer.model)
    held, release = threading.Event(), threading.Event()

    def long_step() -> None:
        with trainer.lock:
            held.set()
            release.wait(10.0)

    t = threading.Thread(target=long_step)
    t.start()
    try:
        held.wait(5.0)
        rgb, depth, T = wall_view(*POSES[1])
        t0 = time.monotonic()
        kf_id = trainer.add_keyframe(rgb, depth, K, T)
        moved = T.copy()
        moved[0, 3] += 0.05
        trainer.update_keyframe_poses({kf_id: moved})  # a keyframe still in the inbox is known
        with pytest.raises(KeyError, match="99"):
            trainer.update_keyframe_poses({99: moved})
        assert time.monotonic() - t0 < 1.0
        assert kf_id == 1 and kf_id not in trainer.store.keyframes and len(trainer.model) == n0
    finally:
        release.set()
        t.join()
    trainer.sync()  # (or the next step, or stop()) applies the inbox in order
    assert np.array_equal(trainer.store.keyframes[kf_id].T_world_cam, moved)
    assert len(trainer.model) == n0 + 200  # seeded from it
    # With the lock free, a keyframe is registered and seeded before add_keyframe returns.
    kf2 = trainer.add_keyframe(*wall_view(*POSES[2])[:2], K, wall_view(*POSES[2])[2])
    assert kf2 in trainer.store.keyframes and len(trainer.model) == n0 + 400


def test_the_caller_seeds_only_its_own_keyframe_and_a_backlog_waits_for_the_trainer(tmp_path):
    # Seeding a whole backlog on the capture thread held a grocery robot's captures up 10-15 s.
    trainer = make_trainer(tmp_path, n_views=1)
    n0 = len(trainer.model)
    with trainer.lock:  # a long step: two keyframes arrive meanwhile (from another thread, as the
        # capture thread's would: the lock is re-entrant)
        t = threading.Thread(
            target=lambda: [trainer.add_keyframe(*wall_view(*p)[:2], K, wall_view(*p)[2]) for p in POSES[1:3]]
        )
        t.start()
        t.join()
    assert trainer.pending_keyframes == 2 and len(trainer.model) == n0
    trainer.update_keyframe_poses({0: wall_view(*POSES[0])[2]})  # the lock is free: poses seed nothing
    assert trainer.pending_keyframes == 2 and {1, 2} <= set(trainer.store.keyframes)
    trainer.add_keyframe(*wall_view(*POSES[3])[:2], K, wall_view(*POSES[3])[2])
    assert trainer.pending_keyframes == 2 and len(trainer.model) == n0 + 200  # one seeded here
    trainer.sync()
    assert trainer.pending_keyframes == 0 and len(trainer.model) == n0 + 600


def test_paused_holds_the_background_loop_until_the_last_caller_leaves(tmp_path):
    trainer = make_trainer(tmp_path, n_views=1, densify_from=10**6)
    trainer.start()
    try:
        deadline = time.monotonic() + 20.0
        while trainer.step_count < 2 and time.monotonic() < deadline:
            time.sleep(0.02)
        with trainer.paused():
            with trainer.paused():
                time.sleep(0.5)  # a step already under way finishes (a few ms on this map)
                held = trainer.step_count
                # a keyframe arriving meanwhile is registered and seeded at once (the lock is free)
                n0 = len(trainer.model)
                kf_id = trainer.add_keyframe(*wall_view(*POSES[1])[:2], K, wall_view(*POSES[1])[2])
                deadline = time.monotonic() + 5.0
                while len(trainer.model) < n0 + 200 and time.monotonic() < deadline:
                    time.sleep(0.01)
                assert kf_id in trainer.store.keyframes and len(trainer.model) == n0 + 200
                time.sleep(0.5)
                assert trainer.step_count == held
            time.sleep(0.3)
            assert trainer.step_count == held  # one caller still holds it
        deadline = time.monotonic() + 20.0
        while trainer.step_count == held and time.monotonic() < deadline:
            time.sleep(0.02)
        assert trainer.step_count > held
    finally:
        trainer.stop()


# Persistence --------------------------------------------------------------------------------------
def test_ply_round_trip_and_3dgs_header(tmp_path):
    trainer = make_trainer(tmp_path, n_views=1)
    trainer.train(3)
    path = tmp_path / "g.ply"
    map_io.write_ply(path, trainer.model)
    header = path.read_bytes().split(b"end_header\n")[0].decode().splitlines()
    assert header[:3] == ["ply", "format binary_little_endian 1.0", "element vertex 200"]
    names = [line.split()[2] for line in header[3:]]
    expected = ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
    expected += [f"f_rest_{i}" for i in range(45)] + ["opacity", "scale_0", "scale_1", "scale_2"]
    expected += ["rot_0", "rot_1", "rot_2", "rot_3"]
    assert names == expected and all(line.startswith("property float ") for line in header[3:])
    data = map_io.read_ply(path)
    p = {k: v.detach().numpy() for k, v in trainer.model.params.items()}
    assert np.array_equal(np.stack([data["x"], data["y"], data["z"]], 1), p["means"])
    assert np.array_equal(data["opacity"], p["raw_opacities"])
    assert np.array_equal(np.stack([data[f"rot_{i}"] for i in range(4)], 1), p["quats"])
    assert np.array_equal(np.stack([data[f"scale_{i}"] for i in range(3)], 1), p["log_scales"])
    # f_rest is channel-major: f_rest_0..14 are the red coefficients of degrees 1..3.
    assert np.array_equal(np.stack([data[f"f_rest_{i}"] for i in range(15)], 1), p["sh_rest"][:, :, 0])
    path.write_bytes(path.read_bytes()[:-10])
    with pytest.raises(ValueError, match="truncated"):
        map_io.read_ply(path)


def test_save_load_resume(tmp_path):
    trainer = make_trainer(tmp_path, n_views=2, sh_degree_every=5)
    trainer.train(20)
    assert trainer.model.active_sh_degree == 3  # raised 0 -> 3 during training
    assert float(trainer.model.params["sh_rest"].detach().abs().max()) > 0  # higher degrees trained
    saved = map_io.save_map(trainer, tmp_path / "map")
    for name in ("gaussians.ply", "model.safetensors", "keyframes.json", "config.yaml"):
        assert (saved / name).is_file()
    psnr_saved = trainer.evaluate_psnr()
    resumed = map_io.load_map(saved, tmp_path / "work2")
    assert (
        resumed.step_count == 20
        and resumed.model.active_sh_degree == 3
        and len(resumed.model) == len(trainer.model)
    )
    assert resumed.config == trainer.config
    for name, value in trainer.model.params.items():
        assert torch.equal(resumed.model.params[name], value.detach())
    state = resumed.model.optimizer.state[resumed.model.params["means"]]
    assert torch.equal(
        state["exp_avg"], trainer.model.optimizer.state[trainer.model.params["means"]]["exp_avg"]
    )
    assert abs(resumed.evaluate_psnr() - psnr_saved) < 1e-6
    assert [kf.steps for kf in resumed.store.keyframes.values()] == [
        kf.steps for kf in trainer.store.keyframes.values()
    ]
    assert resumed.step().step == 21
    assert resumed.add_keyframe(*wall_view(*POSES[2])[:2], K, wall_view(*POSES[2])[2]) == 2


def test_crash_mid_save_leaves_previous_map_loadable(tmp_path, monkeypatch):
    trainer = make_trainer(tmp_path, n_views=1)
    trainer.train(5)
    map_io.save_map(trainer, tmp_path / "map")
    trainer.train(5)

    def crash(*args, **kwargs):
        raise OSError("disk died mid-save")

    monkeypatch.setattr(map_io, "save_file", crash)
    with pytest.raises(OSError, match="mid-save"):
        map_io.save_map(trainer, tmp_path / "map")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map", "work"]  # no temp folder left
    assert map_io.load_map(tmp_path / "map", tmp_path / "w2").step_count == 5
    # A crash between the two renames: the moved-aside old map is still found.
    (tmp_path / "map").rename(tmp_path / ".map.old-deadbeef")
    assert map_io.load_map(tmp_path / "map", tmp_path / "w3").step_count == 5
    monkeypatch.undo()
    map_io.save_map(trainer, tmp_path / "map")
    assert map_io.load_map(tmp_path / "map", tmp_path / "w4").step_count == 10
    assert not list(tmp_path.glob(".map.*"))
