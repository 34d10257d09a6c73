"""Gaussian-splat rasterization: one entry point (:func:`rasterize`), torch and gsplat backends."""

from mapping.splat.rasterize import RasterMeta, RasterOutput, rasterize

__all__ = ["RasterMeta", "RasterOutput", "rasterize"]
