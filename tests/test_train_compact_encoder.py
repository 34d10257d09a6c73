"""The compact encoder training script's negative selection (scripts/train_compact_encoder.py)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import torch
import torch.nn.functional as F

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "train_compact_encoder.py"


def _script():
    spec = importlib.util.spec_from_file_location("train_compact_encoder", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_lookalikes_and_shared_texts_spare_what_a_query_cannot_tell_apart() -> None:
    mod = _script()
    e = torch.eye(4)
    near = F.normalize(e[0] + 0.1 * e[1], dim=0)
    # class 0: texts e0, e2; class 1: near-e0, e2 (same visual phrase); class 2: e3
    text_emb = torch.stack([e[0], e[2], near, e[2], e[3]])
    text_idx = [[0, 1], [2, 3], [4]]
    alike = mod.lookalikes(text_emb, text_idx, 0.8)
    assert alike[0, 1] and alike[1, 0] and not alike[0, 2] and alike.diagonal().all()
    shared = mod.shared_texts(text_emb, text_idx)  # (C, T)
    assert shared.shape == (3, 5)
    assert shared[0].tolist() == [True, True, True, True, False]  # near-e0 (0.995) and e2 repeat
    assert shared[2].tolist() == [False, False, False, False, True]
    # The relevancy loss pushes only the texts in ``below`` under the canonical negatives.
    e8 = torch.eye(8)
    f, t, neg = e8[5:6], e8[:6], e8[7:8]  # a crop that looks like class 5, labelled class 0
    target = F.one_hot(torch.tensor([0]), 6).float()
    none = torch.zeros(1, 6, dtype=torch.bool)
    spared = mod.relevancy_loss(f, t, neg, target, none)
    pushed = mod.relevancy_loss(f, t, neg, target, none | (torch.arange(6) == 5))
    assert pushed > spared + 1  # softplus(10) over the 5 hardest, the other 4 spared
