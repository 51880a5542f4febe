"""NumPy references of the paper's section-2.4 operator chain (shaders/thin.wgsl,
which dilates then thins, and grade.wgsl): dilate by a disk, thin to a one-pixel skeleton
(Zhang-Suen), and grade: 0 on background, the highest value on the skeleton
("bone"), falling linearly toward the edge.

All functions take and return images ``(..., h, w)``; pixels outside the
image count as background.
"""

from __future__ import annotations

import numpy as np

__all__ = ["disk_offsets", "dilate", "thin", "grade", "graded_chain", "grade_value_table"]


def disk_offsets(radius: int) -> list[tuple[int, int]]:
    """(dy, half-width) rows of the digital disk ``dx^2 + dy^2 <= r^2``."""
    r = int(radius)
    return [(dy, int(np.floor(np.sqrt(r * r - dy * dy)))) for dy in range(-r, r + 1)]


def dilate(mask: np.ndarray, radius: int) -> np.ndarray:
    """Binary dilation by the digital disk of ``radius`` pixels (bool)."""
    m = np.asarray(mask).astype(bool)
    if radius <= 0:
        return m.copy()
    h, w = m.shape[-2:]
    r = int(radius)
    pad = np.zeros(m.shape[:-2] + (h + 2 * r, w + 2 * r), dtype=bool)
    pad[..., r : r + h, r : r + w] = m
    out = np.zeros_like(m)
    for dy, half in disk_offsets(r):
        for dx in range(-half, half + 1):
            out |= pad[..., r + dy : r + dy + h, r + dx : r + dx + w]
    return out


def _neighbours(m: np.ndarray):
    """P2..P9 of Zhang-Suen (N, NE, E, SE, S, SW, W, NW) with zero padding."""
    p = np.pad(m, [(0, 0)] * (m.ndim - 2) + [(1, 1), (1, 1)])
    h, w = m.shape[-2:]

    def at(dy, dx):
        return p[..., 1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]

    return [at(-1, 0), at(-1, 1), at(0, 1), at(1, 1), at(1, 0), at(1, -1), at(0, -1), at(-1, -1)]


def thin(mask: np.ndarray, max_iterations: int = 1000) -> np.ndarray:
    """Zhang-Suen thinning (1984) to a one-pixel skeleton (bool).

    Each iteration has two sub-iterations; in each, every pixel is decided
    from the image as it was at the start of the sub-iteration. Stops when an
    iteration deletes nothing.
    """
    m = np.asarray(mask).astype(bool).copy()
    for _ in range(max_iterations):
        changed = False
        for sub in (0, 1):
            n = _neighbours(m)
            b = sum(x.astype(np.uint8) for x in n)
            seq = n + [n[0]]
            a = sum(((~seq[i]) & seq[i + 1]).astype(np.uint8) for i in range(8))
            p2, _, p4, _, p6, _, p8, _ = n
            if sub == 0:
                c = ~(p2 & p4 & p6) & ~(p4 & p6 & p8)
            else:
                c = ~(p2 & p4 & p8) & ~(p2 & p6 & p8)
            delete = m & (b >= 2) & (b <= 6) & (a == 1) & c
            if delete.any():
                m &= ~delete
                changed = True
        if not changed:
            break
    return m


def grade_value_table(radius: int) -> np.ndarray:
    """u8 graded value for each squared distance 0..radius^2 (0 beyond)."""
    r = int(radius)
    d = np.sqrt(np.arange(r * r + 1, dtype=np.float64))
    v = np.floor(255.0 * (r + 1 - d) / (r + 1) + 0.5)
    v[d > r] = 0
    return v.astype(np.uint8)


def grade(skeleton: np.ndarray, radius: int) -> np.ndarray:
    """Graded image (uint8): ``round(255 (R + 1 - d) / (R + 1))`` within ``d <= R``
    of the skeleton, d the Euclidean distance in pixels; 0 elsewhere."""
    s = np.asarray(skeleton).astype(bool)
    h, w = s.shape[-2:]
    r = int(radius)
    inf = np.iinfo(np.int32).max // 4
    # exact Euclidean distance within the radius, separably: rows then columns
    pad = np.zeros(s.shape[:-2] + (h, w + 2 * r), dtype=bool)
    pad[..., r : r + w] = s
    row = np.full(s.shape, inf, dtype=np.int64)
    for dx in range(-r, r + 1):
        row = np.where(pad[..., r + dx : r + dx + w], np.minimum(row, dx * dx), row)
    padr = np.full(s.shape[:-2] + (h + 2 * r, w), inf, dtype=np.int64)
    padr[..., r : r + h, :] = row
    d2 = np.full(s.shape, inf, dtype=np.int64)
    for dy in range(-r, r + 1):
        d2 = np.minimum(d2, padr[..., r + dy : r + dy + h, :] + dy * dy)
    table = grade_value_table(r)
    out = np.zeros(s.shape, dtype=np.uint8)
    near = d2 <= r * r
    out[near] = table[d2[near]]
    return out


def graded_chain(mask: np.ndarray, dilate_radius: int, grade_radius: int) -> np.ndarray:
    """The whole section-2.4 chain: dilate, thin, grade (uint8)."""
    return grade(thin(dilate(mask, dilate_radius)), grade_radius)
