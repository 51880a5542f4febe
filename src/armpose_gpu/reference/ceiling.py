"""NumPy references of the ceiling microkernels (shaders/ceiling_flops.wgsl, ceiling_copy.wgsl)."""

from __future__ import annotations

import numpy as np

__all__ = ["flops_result", "copy_result"]


def flops_result(n: int, iterations: int, a: float, b: float) -> np.ndarray:
    """What ceiling_flops writes per invocation (float32 arithmetic, like the GPU)."""
    i = np.arange(n)
    s = (i % 7).astype(np.float32) * np.float32(0.125)
    x0 = np.stack([s, s + 1, s + 2, s + 3], axis=1).astype(np.float32)
    xs = [x0, x0 + np.float32(0.5), x0 + np.float32(0.25), x0 + np.float32(0.75)]
    a32, b32 = np.float32(a), np.float32(b)
    for _ in range(iterations):
        xs = [x * a32 + b32 for x in xs]
    t = xs[0] + xs[1] + xs[2] + xs[3]
    return t.sum(axis=1, dtype=np.float32)


def copy_result(src: np.ndarray) -> np.ndarray:
    return np.array(src, copy=True)
