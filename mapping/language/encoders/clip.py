"""CLIP encoder for real robots (LEGS/LERF use OpenCLIP ViT-B/16 ``laion2b_s34b_b88k``).

Loads a transformers-format CLIP model (config, weights, tokenizer, ``preprocessor_config.json``)
from a local folder or from the Hugging Face cache, never from the network. Runs on CUDA when
available: on a 2-core CPU a ViT-B/16 crop pyramid costs minutes per keyframe.

Crops are preprocessed as CLIP's image processor does it, batched in torch: resize so the shortest
side is ``size.shortest_edge`` (antialiased bicubic in two 8-bit-rounded passes, as PIL does),
centre crop to ``crop_size``, scale to [0, 1], normalise with the model's mean and std.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from mapping.language.encoders.base import check_crops, check_texts, l2_normalize

# CLIP's own preprocessing constants (transformers.image_utils.OPENAI_CLIP_MEAN/STD): the defaults of
# CLIPImageProcessor when a model folder has no preprocessor_config.json.
CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)
IMAGE_BATCH = 256  # crops per forward pass


def resolve_clip_source(clip_path: str | None, clip_model: str) -> Path:
    """The local folder of the CLIP model: ``clip_path`` if given, else the Hugging Face cache
    snapshot of ``clip_model`` (no download; the error says how to get it)."""
    if clip_path is not None:
        p = Path(clip_path).expanduser()
        if not (p / "config.json").is_file():
            raise FileNotFoundError(
                f"language.clip_path {clip_path!r} is not a CLIP model folder (no config.json); it needs "
                "the transformers files: config.json, model weights, tokenizer, preprocessor_config.json"
            )
        return p
    from huggingface_hub import snapshot_download
    from huggingface_hub.errors import LocalEntryNotFoundError

    try:
        return Path(snapshot_download(clip_model, local_files_only=True))
    except (LocalEntryNotFoundError, OSError) as e:
        raise FileNotFoundError(
            f"CLIP model {clip_model!r} (language.clip_model) is not in the local Hugging Face cache and "
            f"the robot does not download at run time. Download it once on a machine with network: "
            f"`hf download {clip_model}` (or `huggingface-cli download {clip_model}`), or copy the model "
            "folder to the robot and set language.clip_path to it"
        ) from e


class ClipPreprocess:
    """CLIP image preprocessing of uint8 crops (N, h, w, 3) -> (N, 3, crop_h, crop_w) float32.

    Parameters come from the model folder's ``preprocessor_config.json`` (CLIPImageProcessor's
    format); missing keys take CLIPImageProcessor's defaults.
    """

    def __init__(self, shortest_edge: int, crop_hw: tuple[int, int], mean, std) -> None:
        self.shortest_edge, self.crop_hw = int(shortest_edge), (int(crop_hw[0]), int(crop_hw[1]))
        self.mean = torch.tensor(mean, dtype=torch.float32).view(1, 3, 1, 1)
        self.std = torch.tensor(std, dtype=torch.float32).view(1, 3, 1, 1)

    @classmethod
    def from_folder(cls, folder: Path) -> ClipPreprocess:
        f = folder / "preprocessor_config.json"
        cfg = json.loads(f.read_text()) if f.is_file() else {}
        size = cfg.get("size", {"shortest_edge": 224})
        crop = cfg.get("crop_size", {"height": 224, "width": 224})
        if isinstance(size, int):
            size = {"shortest_edge": size}
        if isinstance(crop, int):
            crop = {"height": crop, "width": crop}
        if "shortest_edge" not in size or not cfg.get("do_center_crop", True):
            raise ValueError(
                f"{f}: unsupported CLIP preprocessing {cfg} (needs size.shortest_edge + centre crop)"
            )
        if max(crop["height"], crop["width"]) > size["shortest_edge"]:
            raise ValueError(f"{f}: crop_size {crop} larger than size {size} (padding is not implemented)")
        resample = cfg.get("resample", 3)
        if resample != 3:
            raise ValueError(
                f"{f}: resample {resample} is not bicubic (3), which this preprocessing implements"
            )
        return cls(
            size["shortest_edge"],
            (crop["height"], crop["width"]),
            cfg.get("image_mean", CLIP_MEAN),
            cfg.get("image_std", CLIP_STD),
        )

    def output_size(self, h: int, w: int) -> tuple[int, int]:
        """Size after the shortest-side resize (CLIPImageProcessor's rule: the long side truncated)."""
        s = self.shortest_edge
        return (s, int(s * w / h)) if h <= w else (int(s * h / w), s)

    def __call__(self, crops: np.ndarray, device: torch.device | str = "cpu") -> torch.Tensor:
        crops = check_crops(crops)
        x = torch.from_numpy(np.ascontiguousarray(crops)).to(device).permute(0, 3, 1, 2).float()
        h, w = crops.shape[1:3]
        rh, rw = self.output_size(h, w)
        # Two 1-D passes, columns then rows, each rounded to 8 bits: how PIL (the reference
        # processor's backend) resamples, so high-contrast edges overshoot and clip alike.
        if rw != w:
            x = F.interpolate(x, size=(h, rw), mode="bicubic", antialias=True, align_corners=False)
            x = x.round_().clamp_(0, 255)
        if rh != h:
            x = F.interpolate(x, size=(rh, rw), mode="bicubic", antialias=True, align_corners=False)
            x = x.round_().clamp_(0, 255)
        ch, cw = self.crop_hw
        top, left = (rh - ch) // 2, (rw - cw) // 2
        x = x[:, :, top : top + ch, left : left + cw] / 255.0
        return (x - self.mean.to(x.device)) / self.std.to(x.device)


class ClipEncoder:
    """A transformers CLIPModel as an :class:`~mapping.language.encoders.base.Encoder`; ``name`` "clip".

    ``folder``: a local transformers CLIP model folder (see :func:`resolve_clip_source`).
    ``device``: default CUDA when available, else CPU.
    """

    name = "clip"

    def __init__(self, folder: Path | str, device: str | None = None) -> None:
        from transformers import AutoTokenizer, CLIPModel

        folder = Path(folder)
        self.device = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
        self.model = CLIPModel.from_pretrained(str(folder), local_files_only=True).eval().to(self.device)
        self.tokenizer = AutoTokenizer.from_pretrained(str(folder), local_files_only=True)
        self.preprocess = ClipPreprocess.from_folder(folder)
        self.dim = int(self.model.config.projection_dim)
        self.context_length = int(self.model.config.text_config.max_position_embeddings)

    @staticmethod
    def _features(out) -> torch.Tensor:
        # transformers >= 5 returns a model output whose pooler_output is the projected embedding.
        return out if isinstance(out, torch.Tensor) else out.pooler_output

    def encode_images(self, crops: np.ndarray) -> np.ndarray:
        """crops (N, h, w, 3) uint8 RGB -> (N, dim) float32, L2-normalised."""
        crops = check_crops(crops)
        out = np.empty((len(crops), self.dim), np.float32)
        with torch.inference_mode():
            for i in range(0, len(crops), IMAGE_BATCH):
                px = self.preprocess(crops[i : i + IMAGE_BATCH], self.device)
                f = self._features(self.model.get_image_features(pixel_values=px))
                out[i : i + len(px)] = f.float().cpu().numpy()
        return l2_normalize(out)

    def encode_text(self, texts: list[str]) -> np.ndarray:
        """texts (M,) -> (M, dim) float32, L2-normalised."""
        texts = check_texts(texts)
        if not texts:
            return np.zeros((0, self.dim), np.float32)
        tok = self.tokenizer(
            texts, padding=True, truncation=True, max_length=self.context_length, return_tensors="pt"
        ).to(self.device)
        with torch.inference_mode():
            f = self._features(
                self.model.get_text_features(input_ids=tok["input_ids"], attention_mask=tok["attention_mask"])
            )
        return l2_normalize(f.float().cpu().numpy())
