"""The encoder interface of the language field and the array helpers every encoder shares.

An encoder maps image crops and texts into one embedding space of dimension ``dim``; both sides
return float32 rows of unit L2 norm, so a dot product is a cosine similarity.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import cv2
import numpy as np


@runtime_checkable
class Encoder(Protocol):
    """Image/text encoder used by the language field and queries.

    ``encode_images``: crops (N, h, w, 3) uint8 RGB, any h, w (the encoder resizes) -> (N, dim)
    float32, L2-normalised rows. ``encode_text``: M strings -> (M, dim) float32, L2-normalised rows.
    """

    name: str
    dim: int

    def encode_images(self, crops: np.ndarray) -> np.ndarray: ...

    def encode_text(self, texts: list[str]) -> np.ndarray: ...


def check_crops(crops: np.ndarray) -> np.ndarray:
    """Validate a crop batch: (N, h, w, 3) uint8 RGB with h, w >= 1 (N may be 0)."""
    crops = np.asarray(crops)
    if crops.ndim != 4 or crops.shape[-1] != 3 or min(crops.shape[1:3]) < 1:
        raise ValueError(f"crops must be an (N, h, w, 3) RGB array, got shape {crops.shape}")
    if crops.dtype != np.uint8:
        raise ValueError(f"crops must be uint8 RGB, got dtype {crops.dtype}")
    return crops


def check_texts(texts: list[str]) -> list[str]:
    """Validate a text batch: a list of non-empty strings."""
    if isinstance(texts, str):
        raise ValueError(f"texts must be a list of strings, got the string {texts!r}")
    texts = list(texts)
    for t in texts:
        if not isinstance(t, str) or not t.strip():
            raise ValueError(f"texts must be non-empty strings, got {t!r}")
    return texts


def resize_crops(crops: np.ndarray, size: int) -> np.ndarray:
    """Resize square-ish crops (N, h, w, 3) uint8 to (N, size, size, 3) uint8.

    INTER_AREA averages when shrinking (no aliasing of fine texture) and interpolates bilinearly when
    enlarging, so small pyramid crops and large ones are treated alike.
    """
    crops = check_crops(crops)
    n, h, w, _ = crops.shape
    if (h, w) == (size, size):
        return np.ascontiguousarray(crops)
    out = np.empty((n, size, size, 3), np.uint8)
    for i in range(n):
        out[i] = cv2.resize(crops[i], (size, size), interpolation=cv2.INTER_AREA)
    return out


def l2_normalize(x: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """Rows of ``x`` (N, D) scaled to unit L2 norm, as float32."""
    x = np.asarray(x, np.float32)
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), eps)
