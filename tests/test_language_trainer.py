"""Language field training with the splat: a synthetic coloured scene and the stand-in encoder."""

from __future__ import annotations

import os
import time
from functools import partial

import numpy as np
import pytest
import torch
from language_standin import PALETTE, StandInEncoder

from hardware.config import load_robot_config
from mapping.language.field import FieldConfig, HashGridConfig
from mapping.language.persistence import (
    has_field,
    load_crop_evidence,
    load_field,
    load_language_trainer,
    save_language,
)
from mapping.language.query import LanguageMap
from mapping.language.trainer import LanguageTrainer, LanguageTrainerConfig
from mapping.map_io import save_map
from mapping.splat.trainer import Trainer, TrainerConfig

CENTRES = {"red": (0.8, 0.8, 0.15), "green": (2.2, 0.8, 0.15), "blue": (1.5, 2.2, 0.15)}
W, H, F = 80, 60, 70.0


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Camera-to-world (4, 4), OpenCV optical axes, world z up."""
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.c_[x, np.cross(z, x), z]
    T[:3, 3] = eye
    return T


def coloured_scene(tmp_path) -> Trainer:
    """A grey floor with a red, a green and a blue blob, and 8 rendered keyframes around it."""
    rng = np.random.default_rng(0)
    g = np.arange(0.0, 3.0, 0.06)
    floor = np.array([(x, y, 0.0) for x in g for y in g])
    parts, colours = [floor], [np.tile(np.array(PALETTE["grey"]) / 255, (len(floor), 1))]
    for name, c in CENTRES.items():
        blob = np.asarray(c) + rng.normal(0, 0.12, (400, 3))
        parts.append(blob)
        colours.append(np.tile(np.array(PALETTE[name]) / 255, (400, 1)))
    means = torch.from_numpy(np.vstack(parts)).float()
    splat = Trainer(TrainerConfig(max_per_tile=128), tmp_path / "splat")
    scales = torch.full((len(means),), 0.04)
    splat.model.append(
        splat.model.new_rows(means, scales, torch.from_numpy(np.vstack(colours)).float(), 0.95)
    )
    splat.reset_densify_stats()  # rows added outside add_keyframe
    K = np.array([[F, 0, (W - 1) / 2], [0, F, (H - 1) / 2], [0, 0, 1]])
    centre = np.array([1.5, 1.5, 0.1])
    for i in range(8):
        a = 2 * np.pi * i / 8
        T = look_at(centre + np.array([1.8 * np.cos(a), 1.8 * np.sin(a), 1.4]), centre)
        with torch.no_grad():
            out = splat.render(T, K, W, H)
        rgb = (out.features.clamp(0, 1).numpy() * 255).round().astype(np.uint8)
        kf = splat.store.write(i, rgb, out.depth.numpy(), K, T)
        splat.store.register(kf)
        splat.next_id = i + 1
    return splat


def small_field() -> FieldConfig:
    return FieldConfig(
        grids=(HashGridConfig(4, 8, 32, 14, 2), HashGridConfig(4, 32, 96, 14, 2)), hidden_width=64
    )


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    # The field's MLP is initialised from torch's global RNG: seed it, or the result depends on which
    # tests ran before in the same process.
    torch.manual_seed(int(os.environ.get("LEGS_TEST_SEED", "0")))
    tmp = tmp_path_factory.mktemp("lang")
    splat = coloured_scene(tmp)
    enc = StandInEncoder()
    lang = load_robot_config().language
    lt = LanguageTrainer(
        lang, enc, tmp / "lang", LanguageTrainerConfig(field=small_field(), half_extent_m=3.0)
    )
    for kf_id in splat.store.keyframes:
        rgb, _ = splat.store.images(kf_id)
        lt.add_keyframe(kf_id, rgb)
    lt.pyramid.wait()
    results = []
    for _ in range(60):
        with splat.lock:
            results.append(lt.step(splat))
    yield splat, lt, enc, lang, results
    lt.stop()


def test_training_reduces_the_loss(trained):
    _, lt, _, _, results = trained
    assert all(r is not None for r in results)
    first = np.mean([r.loss for r in results[:20]])
    last = np.mean([r.loss for r in results[-20:]])
    assert last < 0.5 * first
    assert np.mean([r.cosine for r in results[-20:]]) > 0.85
    # At most pixel_fraction of the image (under the max_pixels cap) is supervised, drawn from the
    # pixels the splat covers (the scene fills about half of each view).
    n_want = min(lt.config.max_pixels, round(lt.lang.pixel_fraction * W * H))
    pixels = np.array([r.pixels for r in results])
    assert pixels.max() <= n_want and pixels.mean() > 0.3 * n_want


@pytest.mark.parametrize("colour", list(CENTRES))
def test_query_localizes_the_right_cluster(trained, colour):
    splat, lt, enc, lang, _ = trained
    lmap = LanguageMap(splat.model.snapshot(), lt.field, enc, lang)
    res = lmap.query(colour)
    assert res.found, res.score
    dist = {c: np.linalg.norm(res.point - np.asarray(p)) for c, p in CENTRES.items()}
    assert min(dist, key=dist.get) == colour and dist[colour] < 0.5  # blobs are 1.4+ m apart
    assert not lmap.query("purple").found


def test_field_saved_with_the_map_round_trips(trained, tmp_path):
    splat, lt, enc, lang, _ = trained
    path = save_map(splat, tmp_path / "map", extra_writers=[partial(save_language, lt)])
    assert has_field(path)
    fld, steps = load_field(path, enc)
    assert steps == lt.step_count
    x = torch.rand(50, 3) * 3
    with torch.no_grad():
        assert torch.allclose(fld(x, 0.5), lt.field(x, 0.5), atol=1e-6)
    resumed = load_language_trainer(path, lang, enc, tmp_path / "work")
    assert resumed.pyramid.ready_ids() == sorted(splat.store.keyframes)
    assert resumed.step_count == lt.step_count
    with splat.lock:
        assert resumed.step(splat) is not None
    resumed.stop()

    class Other(StandInEncoder):
        name = "other"

    with pytest.raises(ValueError, match="trained for encoder"):
        load_field(path, Other())


def test_crop_evidence_of_a_saved_map_localizes_each_cluster(trained, tmp_path):
    splat, lt, enc, lang, _ = trained
    path = save_map(splat, tmp_path / "map", extra_writers=[partial(save_language, lt)])
    evidence, poses = load_crop_evidence(path, lang, enc)
    assert len(evidence) == len(splat.store.keyframes) and set(poses) == set(splat.store.keyframes)
    for colour, centre in CENTRES.items():
        cands = evidence.candidates(colour, poses)
        assert cands and cands[0].source == "crops" and cands[0].score >= lang.found_threshold, colour
        assert np.linalg.norm(cands[0].point - np.asarray(centre)) < 0.5, (colour, cands[0].point)
    top = evidence.candidates("purple", poses)
    assert not top or top[0].score < lang.found_threshold


def test_co_trainer_hook_runs_in_the_background_loop(tmp_path):
    splat = coloured_scene(tmp_path)
    lt = LanguageTrainer(
        load_robot_config().language, StandInEncoder(), tmp_path / "lang",
        LanguageTrainerConfig(field=small_field(), every=2),
    )  # fmt: skip
    lt.attach(splat)
    for kf_id in splat.store.keyframes:
        lt.add_keyframe(kf_id, splat.store.images(kf_id)[0])
    splat.start()
    try:
        deadline = time.monotonic() + 60
        while lt.step_count < 3 and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        splat.stop()
        lt.stop()
    assert lt.step_count >= 3
    assert lt.step_count <= splat.step_count // 2 + 1


def test_query_cli_rejects_bad_input(tmp_path, capsys):
    from skills.cli import EXIT_BAD_INPUT, main

    assert main(["query", "red mug", "--map", str(tmp_path / "nope")]) == EXIT_BAD_INPUT
    assert "not a folder" in capsys.readouterr().err
    assert main(["query", "red mug", "--map", str(tmp_path), "--heatmap", "x.png"]) == EXIT_BAD_INPUT
    assert "go together" in capsys.readouterr().err
    assert main(["query", "red mug", "--map", str(tmp_path)]) == EXIT_BAD_INPUT
    assert "no language field" in capsys.readouterr().err


@pytest.mark.parametrize("field_only", [False, True])
def test_query_cli_answers_from_a_saved_map(trained, tmp_path, capsys, monkeypatch, field_only):
    import json

    import mapping.language.encoders as encoders
    from skills.cli import EXIT_OK, main

    splat, lt, enc, _, _ = trained
    path = save_map(splat, tmp_path / "map", extra_writers=[partial(save_language, lt)])
    monkeypatch.setattr(encoders, "load_encoder", lambda cfg: enc)  # the map's encoder, offline
    argv = ["query", "red", "--map", str(path), "--json", "--top-k", "2"] + ["--field-only"] * field_only
    assert main(argv) == EXIT_OK
    out = json.loads(capsys.readouterr().out)
    assert out["query"] == "red" and 1 <= len(out["candidates"]) <= 2 and out["latency_ms"] > 0
    sources = {c["source"] for c in out["candidates"]}
    assert (sources == {"field"}) if field_only else ("crops" in sources)
    if not field_only:  # the crops alone localize it after 60 field steps (the field may not yet)
        assert out["found"] and np.linalg.norm(np.array(out["point"]) - CENTRES["red"]) < 0.5, out
