"""Saving the language field beside a splat map (``<map>/language/``).

Layout:
- ``field.safetensors``: the hash tables and MLP weights (``state_dict`` names) plus the box buffers
  ``lo``/``hi``; metadata ``format_version``, ``encoder`` (name), ``dim``, ``field_config`` (JSON) and
  ``steps`` (language steps trained).
- ``crops/<id>.safetensors``: the crop-pyramid embeddings of each splat keyframe (float16), so training
  can resume without re-embedding.

:func:`save_language` is passed to :func:`mapping.map_io.save_map` as an extra writer, so the field is
written into the same atomic map folder as the Gaussians. The per-Gaussian query cache is rebuilt on
load (:class:`~mapping.language.query.LanguageMap`), since it depends on both.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

import numpy as np
from safetensors import safe_open
from safetensors.torch import save_file

from mapping.language.crop_evidence import CropEvidence, index_keyframes
from mapping.language.encoders.base import Encoder
from mapping.language.field import FieldConfig, LanguageField
from mapping.language.pyramid import PyramidEmbeddings
from mapping.language.query import LanguageMap, QueryConfig
from mapping.language.trainer import LanguageTrainer
from mapping.map_io import load_map

FORMAT_VERSION = 1
FOLDER = "language"


def save_language(trainer: LanguageTrainer, map_folder: Path | str) -> None:
    """Write ``trainer``'s field (if it has trained) and crop cache into ``<map_folder>/language/``."""
    out = Path(map_folder) / FOLDER
    (out / "crops").mkdir(parents=True, exist_ok=True)
    with trainer.lock:
        fld = trainer.field
        if fld is not None:
            meta = {
                "format_version": str(FORMAT_VERSION),
                "encoder": trainer.encoder.name,
                "dim": str(fld.dim),
                "field_config": json.dumps(fld.config.to_dict()),
                "steps": str(trainer.step_count),
            }
            tensors = {k: v.detach().contiguous() for k, v in fld.state_dict().items()}
            save_file(tensors, str(out / "field.safetensors"), metadata=meta)
    for kf_id in trainer.pyramid.ready_ids():
        shutil.copyfile(trainer.pyramid.path(kf_id), out / "crops" / trainer.pyramid.path(kf_id).name)


def has_field(map_folder: Path | str) -> bool:
    return (Path(map_folder) / FOLDER / "field.safetensors").is_file()


def load_field(map_folder: Path | str, encoder: Encoder | None = None) -> tuple[LanguageField, int]:
    """(field, language steps trained) saved in ``map_folder``; checks it was trained for ``encoder``."""
    path = Path(map_folder) / FOLDER / "field.safetensors"
    if not path.is_file():
        raise FileNotFoundError(f"map {map_folder} has no language field ({path} missing)")
    with safe_open(str(path), framework="pt") as f:
        meta = f.metadata() or {}
        tensors = {k: f.get_tensor(k) for k in f.keys()}
    if int(meta.get("format_version", -1)) != FORMAT_VERSION:
        raise ValueError(f"{path}: format_version {meta.get('format_version')} != {FORMAT_VERSION}")
    if encoder is not None and (meta["encoder"] != encoder.name or int(meta["dim"]) != encoder.dim):
        raise ValueError(
            f"{path}: field trained for encoder {meta['encoder']!r} (dim {meta['dim']}), "
            f"not {encoder.name!r} (dim {encoder.dim})"
        )
    config = FieldConfig.from_dict(json.loads(meta["field_config"]))
    fld = LanguageField(int(meta["dim"]), tensors["lo"].numpy(), tensors["hi"].numpy(), config)
    fld.load_state_dict(tensors)
    return fld, int(meta["steps"])


def load_language_trainer(
    map_folder: Path | str, lang, encoder: Encoder, workdir: Path | str, **kwargs
) -> LanguageTrainer:
    """A :class:`LanguageTrainer` resuming the field and crop cache saved in ``map_folder``."""
    src = Path(map_folder) / FOLDER / "crops"
    dst = Path(workdir) / "crops"
    if src.is_dir():
        shutil.copytree(src, dst, dirs_exist_ok=True)
    trainer = LanguageTrainer(lang, encoder, workdir, **kwargs)
    if has_field(map_folder):
        fld, steps = load_field(map_folder, encoder)
        trainer.set_field(fld)
        trainer.step_count = steps
    return trainer


def load_language_map(
    map_folder: Path | str, lang, encoder: Encoder, config: QueryConfig | None = None
) -> LanguageMap:
    """A :class:`LanguageMap` over a saved map's Gaussians and language field (cache built here)."""
    with tempfile.TemporaryDirectory(prefix="legs-query-") as work:
        snapshot = load_map(map_folder, work).model.snapshot()
    fld, _ = load_field(map_folder, encoder)
    return LanguageMap(snapshot, fld, encoder, lang, config)


class _SavedPyramids:
    """``get(id)``: a saved keyframe's crop pyramid (``<map>/language/crops/<id>.safetensors``) or None."""

    def __init__(self, folder: Path, crop_pyramid) -> None:
        self.folder, self.cp = folder, crop_pyramid

    def get(self, kf_id: int) -> PyramidEmbeddings | None:
        path = self.folder / f"{kf_id:06d}.safetensors"
        if not path.is_file():
            return None
        return PyramidEmbeddings.load(path, self.cp.n_scales, self.cp.min_scale, self.cp.max_scale)


class _SavedKeyframe:
    def __init__(self, folder: Path, e: dict) -> None:
        self.depth_path = folder / e["depth"]
        self.K = np.array(e["K"], np.float64)
        self.T_world_cam = np.array(e["T_world_cam"], np.float64)


def load_crop_evidence(
    map_folder: Path | str, lang, encoder: Encoder
) -> tuple[CropEvidence, dict[int, np.ndarray]]:
    """The crop evidence of a saved map (its keyframes' saved pyramids and depth images) and the
    keyframe poses (id -> T_world_cam): :func:`mapping.language.crop_evidence.with_crop_evidence`."""
    folder = Path(map_folder)
    entries = json.loads((folder / "keyframes.json").read_text())["keyframes"]
    keyframes = {int(e["id"]): _SavedKeyframe(folder, e) for e in entries}
    evidence = CropEvidence(encoder, list(lang.negatives))
    poses = index_keyframes(evidence, _SavedPyramids(folder / FOLDER / "crops", lang.crop_pyramid), keyframes)
    return evidence, poses
