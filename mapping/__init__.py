"""Mapping: tracking, GTSAM backend, Gaussian splat, language field, map persistence."""
