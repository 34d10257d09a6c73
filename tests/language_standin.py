"""A small deterministic stand-in encoder for the language tests (follows the Encoder protocol).

Image side: the share of each crop's pixels nearest to each palette colour (a colour histogram), so a
red crop embeds near "red" and a grey one near the background direction. Text side: a fixed table,
colour names -> that colour's axis; the canonical negatives and unknown words -> mostly the grey axis.
"""

from __future__ import annotations

import numpy as np

PALETTE = {
    "red": (220, 30, 30),
    "green": (30, 200, 40),
    "blue": (30, 40, 220),
    "yellow": (230, 220, 30),
    "purple": (150, 30, 170),
    "grey": (128, 128, 128),
}
NAMES = list(PALETTE)


class StandInEncoder:
    name = "standin-colour"
    dim = len(PALETTE)

    def __init__(self) -> None:
        self.calls = 0

    def encode_images(self, crops: np.ndarray) -> np.ndarray:
        crops = np.asarray(crops)
        assert crops.ndim == 4 and crops.shape[-1] == 3 and crops.dtype == np.uint8
        self.calls += len(crops)
        pal = np.array(list(PALETTE.values()), np.float32)  # (D, 3)
        px = crops.reshape(len(crops), -1, 3).astype(np.float32)
        nearest = np.argmin(((px[:, :, None, :] - pal[None, None]) ** 2).sum(-1), axis=-1)  # (N, P)
        hist = np.stack([(nearest == i).mean(axis=1) for i in range(self.dim)], axis=1).astype(np.float32)
        hist[:, NAMES.index("grey")] += 0.05  # never the zero vector
        return hist / np.linalg.norm(hist, axis=1, keepdims=True)

    def encode_text(self, texts: list[str]) -> np.ndarray:
        out = np.zeros((len(texts), self.dim), np.float32)
        for i, t in enumerate(texts):
            words = [w for w in t.lower().split() if w in PALETTE]
            if words:
                out[i, NAMES.index(words[0])] = 1.0
                out[i, NAMES.index("grey")] = 0.1
            else:  # "object", "things", "stuff", "texture", anything else: background
                out[i, NAMES.index("grey")] = 1.0
                out[i] += 0.15
        return out / np.linalg.norm(out, axis=1, keepdims=True)
