"""Shapes the terrain generators (``sim.terrains``, ``sim.steep_terrains``) are built from.

Pure NumPy on meshgrid arrays ``gx``, ``gy`` (m): slopes, scaling to a slope, Gaussian bumps,
distances from a line, the smoothstep ramp and gentle rolling ground.
"""

from __future__ import annotations

import numpy as np

# Gaussian full width at half maximum, in standard deviations.
FWHM = 2.0 * np.sqrt(2.0 * np.log(2.0))
# The steepest flank of a unit Gaussian exp(-r^2 / 2 sigma^2), times sigma.
GAUSS_SLOPE = np.exp(-0.5)


def gradient_norm(heights: np.ndarray, resolution: float) -> np.ndarray:
    """Return the slope (rise over run) of each cell, by central differences."""
    gy, gx = np.gradient(heights, resolution)
    return np.hypot(gx, gy)


def max_slope_deg_of(heights: np.ndarray, resolution: float) -> float:
    """Steepest slope of a height array in degrees (central differences)."""
    return float(np.degrees(np.arctan(gradient_norm(heights, resolution).max())))


def scaled(heights: np.ndarray, resolution: float, slope_deg: float) -> np.ndarray:
    """``heights`` scaled so that its steepest cell has the given slope."""
    steepest = gradient_norm(heights, resolution).max()
    if steepest <= 0.0:
        return heights
    return heights * (np.tan(np.radians(slope_deg)) / steepest)


def bumps(rng: np.random.Generator, gx: np.ndarray, gy: np.ndarray, count: int,
          sigma: tuple[float, float]) -> np.ndarray:
    """Sum of ``count`` Gaussian bumps of random sign, centre and width (unscaled)."""
    span_x = (gx.min() - 2.0, gx.max() + 2.0)
    span_y = (gy.min() - 2.0, gy.max() + 2.0)
    heights = np.zeros_like(gx)
    for _ in range(count):
        cx, cy = rng.uniform(*span_x), rng.uniform(*span_y)
        s = rng.uniform(*sigma)
        heights += rng.normal() * s * np.exp(-((gx - cx) ** 2 + (gy - cy) ** 2) / (2 * s * s))
    return heights


def line_distance(gx: np.ndarray, gy: np.ndarray, point: tuple[float, float],
                  direction_rad: float) -> np.ndarray:
    """Signed distance of each grid point from the line through ``point`` along a heading."""
    return (-(gx - point[0]) * np.sin(direction_rad) + (gy - point[1]) * np.cos(direction_rad))


def smoothstep(t: np.ndarray) -> np.ndarray:
    """Return 3t^2 - 2t^3 of t clipped to [0, 1]; its steepest slope is 1.5, at t = 0.5."""
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def rolling(rng: np.random.Generator, gx: np.ndarray, gy: np.ndarray, res: float,
            slope_deg: float) -> np.ndarray:
    """Gentle rolling ground: wide Gaussian bumps (sigma 3-6 m) scaled to ``slope_deg``."""
    count = max(4, int(np.ptp(gx) * np.ptp(gy) / 40.0))
    return scaled(bumps(rng, gx, gy, count, (3.0, 6.0)), res, slope_deg)
