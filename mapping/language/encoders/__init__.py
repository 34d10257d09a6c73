"""Image/text encoders of the language field (see :class:`~mapping.language.encoders.base.Encoder`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from mapping.language.encoders.base import Encoder

if TYPE_CHECKING:
    from hardware.config import Language

ENCODER_NAMES = ("compact", "clip")


def load_encoder(language_cfg: Language, device: str | None = None) -> Encoder:
    """The encoder robot.yaml's ``language`` section names: ``compact`` (bundled weights unless
    ``compact_weights`` is set; CPU) or ``clip`` (``clip_path`` if set, else ``clip_model`` from the
    local Hugging Face cache; CUDA when available). ``device`` overrides the default device."""
    name = language_cfg.encoder
    if name == "compact":
        from mapping.language.encoders.compact import CompactEncoder

        return CompactEncoder(language_cfg.compact_weights, device=device)
    if name == "clip":
        from mapping.language.encoders.clip import ClipEncoder, resolve_clip_source

        return ClipEncoder(
            resolve_clip_source(language_cfg.clip_path, language_cfg.clip_model), device=device
        )
    raise ValueError(f"language.encoder: unknown encoder {name!r}; valid: {list(ENCODER_NAMES)}")


__all__ = ["ENCODER_NAMES", "Encoder", "load_encoder"]
