"""LERF relevancy: how much more an embedding matches the query than the canonical negatives.

relevancy(phi, q) = min_i softmax(10 * [phi . q, phi . c_i])_0 over negatives c_i ("object",
"things", "stuff", "texture"). For two logits softmax(...)_0 = sigmoid(10 * (phi . q - phi . c_i)),
and the minimum over i is the term with the largest phi . c_i, so
relevancy = sigmoid(10 * (phi . q - max_i phi . c_i)), in (0, 1); 0.5 = as close to the query as to
the closest negative.
"""

from __future__ import annotations

import torch

TEMPERATURE = 10.0  # LERF's softmax temperature


def relevancy_from_dots(pos: torch.Tensor, neg_max: torch.Tensor) -> torch.Tensor:
    """pos (...) = phi . q and neg_max (...) = max_i phi . c_i -> relevancy (...) in (0, 1)."""
    return torch.sigmoid(TEMPERATURE * (pos - neg_max))


def relevancy(embeds: torch.Tensor, query: torch.Tensor, negatives: torch.Tensor) -> torch.Tensor:
    """embeds (N, D) unit rows, query (D,) unit, negatives (K, D) unit rows -> (N,) relevancy."""
    if embeds.dim() != 2 or query.shape != (embeds.shape[1],) or negatives.dim() != 2:
        raise ValueError(
            f"need embeds (N, D), query (D,), negatives (K, D); got {tuple(embeds.shape)}, "
            f"{tuple(query.shape)}, {tuple(negatives.shape)}"
        )
    if negatives.shape[0] == 0 or negatives.shape[1] != embeds.shape[1]:
        raise ValueError(f"negatives must be (K >= 1, D={embeds.shape[1]}), got {tuple(negatives.shape)}")
    return relevancy_from_dots(embeds @ query, (embeds @ negatives.T).max(dim=1).values)
