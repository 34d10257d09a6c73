"""Map persistence: one folder per map, written atomically.

Layout of ``<map>/``:
- ``gaussians.ply``: the Gaussians in the standard 3DGS layout (binary little-endian float32
  ``x y z nx ny nz f_dc_0..2 f_rest_0..M opacity scale_0..2 rot_0..3``; opacity as a logit, scales
  as logs, rot wxyz, f_rest channel-major) that 3DGS viewers open.
- ``model.safetensors``: the same parameters at full precision plus the Adam moments; metadata
  holds the step count and active SH degree, so training resumes where it stopped.
- ``keyframes.json``: per keyframe id, camera-to-world pose, intrinsics, size, steps trained and the
  relative paths of its images in ``keyframes/``.
- ``config.yaml``: the :class:`~mapping.splat.trainer.TrainerConfig`.

Saving writes everything into a hidden sibling folder, fsyncs it, then swaps it in with renames.
A crash before the swap leaves the previous map untouched; the one instant between the two renames
(old map moved aside, new not yet in place) is recovered by :func:`load_map`, which falls back to
the moved-aside copy.
"""

from __future__ import annotations

import json
import os
import shutil
import uuid
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch
import yaml
from safetensors import safe_open
from safetensors.torch import save_file

from mapping.splat.model import GaussianModel
from mapping.splat.trainer import Keyframe, Trainer, TrainerConfig

FORMAT_VERSION = 1
_PLY_TYPES = {"float": "<f4", "float32": "<f4", "double": "<f8", "uchar": "u1", "uint8": "u1", "int": "<i4"}


def ply_property_names(num_rest: int) -> list[str]:
    """3DGS vertex property names for ``num_rest`` f_rest values (3 * (K - 1))."""
    return [
        *("x", "y", "z", "nx", "ny", "nz"),
        *(f"f_dc_{i}" for i in range(3)),
        *(f"f_rest_{i}" for i in range(num_rest)),
        "opacity",
        *(f"scale_{i}" for i in range(3)),
        *(f"rot_{i}" for i in range(4)),
    ]


def gaussians_to_ply_array(model: GaussianModel) -> np.ndarray:
    """(N,) structured float32 array of the model in 3DGS ply order."""
    p = {k: v.detach().cpu().numpy().astype(np.float32) for k, v in model.params.items()}
    n = len(model)
    k1 = p["sh_rest"].shape[1]
    rest = p["sh_rest"].transpose(0, 2, 1).reshape(n, 3 * k1)  # (N, 3, K-1): channel-major as 3DGS
    cols = [p["means"], np.zeros((n, 3), np.float32), p["sh_dc"], rest, p["raw_opacities"][:, None]]
    cols += [p["log_scales"], p["quats"]]
    flat = np.concatenate(cols, axis=1)
    names = ply_property_names(rest.shape[1])
    arr = np.empty(n, dtype=[(name, "<f4") for name in names])
    for i, name in enumerate(names):
        arr[name] = flat[:, i]
    return arr


def write_ply(path: Path | str, model: GaussianModel) -> None:
    """Write the model as a binary little-endian 3DGS ``.ply``."""
    arr = gaussians_to_ply_array(model)
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(arr)}"]
    header += [f"property float {name}" for name in arr.dtype.names]
    header.append("end_header")
    with open(path, "wb") as f:
        f.write(("\n".join(header) + "\n").encode("ascii"))
        f.write(arr.tobytes())


def read_ply(path: Path | str) -> np.ndarray:
    """Read a binary little-endian ply's vertex element as a structured array (fields by name)."""
    with open(path, "rb") as f:
        if f.readline().strip() != b"ply":
            raise ValueError(f"{path}: not a ply file")
        n, props, fmt = None, [], None
        while True:
            line = f.readline()
            if not line:
                raise ValueError(f"{path}: ply header has no end_header")
            words = line.decode("ascii").split()
            if not words:
                continue
            if words[0] == "format":
                fmt = words[1]
            elif words[0] == "element":
                if words[1] != "vertex" or n is not None:
                    raise ValueError(f"{path}: only a single 'vertex' element is supported, got {words[1]!r}")
                n = int(words[2])
            elif words[0] == "property":
                if words[1] not in _PLY_TYPES:
                    raise ValueError(f"{path}: unsupported ply property type {words[1]!r}")
                props.append((words[2], _PLY_TYPES[words[1]]))
            elif words[0] == "end_header":
                break
        if fmt != "binary_little_endian" or n is None:
            raise ValueError(f"{path}: expected a binary_little_endian ply with a vertex element, got {fmt}")
        dtype = np.dtype(props)
        data = f.read(n * dtype.itemsize)
    if len(data) != n * dtype.itemsize:
        raise ValueError(f"{path}: truncated ply ({len(data)} of {n * dtype.itemsize} vertex bytes)")
    return np.frombuffer(data, dtype=dtype)


def _fsync_tree(folder: Path) -> None:
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            with open(p, "rb") as f:
                os.fsync(f.fileno())
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_map(trainer: Trainer, folder: Path, extra_writers: Sequence[Callable[[Path], None]] = ()) -> None:
    folder.mkdir(parents=True)
    kf_dir = folder / "keyframes"
    kf_dir.mkdir()
    with trainer.lock:
        trainer.sync()  # keyframes still in the inbox belong to the map
        write_ply(folder / "gaussians.ply", trainer.model)
        metadata = {
            "format_version": str(FORMAT_VERSION),
            "step": str(trainer.step_count),
            "active_sh_degree": str(trainer.model.active_sh_degree),
            "next_keyframe_id": str(trainer.next_id),
        }
        save_file(trainer.model.tensors(), str(folder / "model.safetensors"), metadata=metadata)
        entries = []
        for kf in sorted(trainer.store.keyframes.values(), key=lambda k: k.id):
            rgb_name, depth_name = kf.rgb_path.name, kf.depth_path.name
            shutil.copyfile(kf.rgb_path, kf_dir / rgb_name)
            shutil.copyfile(kf.depth_path, kf_dir / depth_name)
            entries.append(
                {
                    "id": kf.id,
                    "T_world_cam": kf.T_world_cam.tolist(),
                    "K": kf.K.tolist(),
                    "width": kf.width,
                    "height": kf.height,
                    "steps": kf.steps,
                    "rgb": f"keyframes/{rgb_name}",
                    "depth": f"keyframes/{depth_name}",
                }
            )
        (folder / "keyframes.json").write_text(json.dumps({"keyframes": entries}, indent=1))
        (folder / "config.yaml").write_text(yaml.safe_dump(trainer.config.to_dict(), sort_keys=False))
        for write in extra_writers:  # e.g. the language field (mapping.language.persistence.save_language)
            write(folder)


def save_map(
    trainer: Trainer, path: Path | str, extra_writers: Sequence[Callable[[Path], None]] = ()
) -> Path:
    """Save the trainer's map to folder ``path`` atomically (replacing an existing map there).

    ``extra_writers``: functions writing more files into the new map folder, under the trainer's lock.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tag = uuid.uuid4().hex[:8]
    tmp = path.parent / f".{path.name}.tmp-{tag}"
    old = path.parent / f".{path.name}.old-{tag}"
    try:
        _write_map(trainer, tmp, extra_writers)
        _fsync_tree(tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if path.exists():
        os.rename(path, old)
    os.rename(tmp, path)
    shutil.rmtree(old, ignore_errors=True)
    for stale in path.parent.glob(f".{path.name}.old-*"):  # left by a crash between the renames
        shutil.rmtree(stale, ignore_errors=True)
    return path


def _resolve(path: Path) -> Path:
    """``path``, or the moved-aside copy a crash between save_map's two renames left behind."""
    if path.is_dir():
        return path
    olds = sorted(path.parent.glob(f".{path.name}.old-*"), key=lambda p: p.stat().st_mtime)
    if olds:
        return olds[-1]
    raise FileNotFoundError(f"no map folder at {path}")


def load_map(path: Path | str, workdir: Path | str) -> Trainer:
    """Load a saved map into a new :class:`Trainer` whose keyframe images live in ``workdir``.

    Training continues from the saved step with the saved Adam state.
    """
    folder = _resolve(Path(path))
    for name in ("config.yaml", "keyframes.json", "model.safetensors", "gaussians.ply"):
        if not (folder / name).is_file():
            raise FileNotFoundError(f"map {folder} lacks {name}")
    config = TrainerConfig(**yaml.safe_load((folder / "config.yaml").read_text()))
    trainer = Trainer(config, workdir)
    with safe_open(str(folder / "model.safetensors"), framework="pt") as f:
        meta = f.metadata() or {}
        tensors = {k: f.get_tensor(k) for k in f.keys()}
    if int(meta.get("format_version", -1)) != FORMAT_VERSION:
        raise ValueError(
            f"{folder}/model.safetensors: format_version {meta.get('format_version')} != {FORMAT_VERSION}"
        )
    trainer.model.load_tensors({k: v.to(torch.float32) for k, v in tensors.items()})
    trainer.model.active_sh_degree = int(meta["active_sh_degree"])
    trainer.step_count = int(meta["step"])
    trainer.next_id = int(meta["next_keyframe_id"])
    trainer.reset_densify_stats()
    for e in json.loads((folder / "keyframes.json").read_text())["keyframes"]:
        kf = Keyframe(
            id=int(e["id"]),
            K=np.array(e["K"], dtype=np.float64),
            T_world_cam=np.array(e["T_world_cam"], dtype=np.float64),
            width=int(e["width"]),
            height=int(e["height"]),
            rgb_path=trainer.store.folder / Path(e["rgb"]).name,
            depth_path=trainer.store.folder / Path(e["depth"]).name,
            steps=int(e["steps"]),
        )
        shutil.copyfile(folder / e["rgb"], kf.rgb_path)
        shutil.copyfile(folder / e["depth"], kf.depth_path)
        trainer.store.register(kf)
    return trainer
