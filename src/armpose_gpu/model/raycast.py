"""Rays against the body's solids: the exact geometry the silhouette kernel, its NumPy reference,
the scene renderer and the bone model's occlusion test share.

Each ``*_t`` function returns the distance along unit rays to the nearest hit
of one solid (inf where a ray misses); :func:`cast_rays` finds the nearest
solid of a posed body and its :class:`~armpose_gpu.model.solids.Label`. The
same tests, in WGSL, are ``capsule_t``, ``box_t`` and ``head_t`` of
``shaders/silhouette.wgsl``.
"""

from __future__ import annotations

import numpy as np

from .solids import CAPSULE_LABELS, N_CAPSULES, Label, StaticSolids

__all__ = ["capsule_t", "box_t", "ellipsoid_t", "cast_rays", "PRIM_BOX", "PRIM_HEAD"]

PRIM_BOX = N_CAPSULES  # primitive index of the torso box in cast_rays' output
PRIM_HEAD = N_CAPSULES + 1


def _dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Row-wise dot products; a (3,) operand is shared by every row (a matrix product then)."""
    if x.ndim == 1 or y.ndim == 1:
        return x @ y if y.ndim == 1 else y @ x
    return np.einsum("ij,ij->i", x, y)


def capsule_t(ro: np.ndarray, rd: np.ndarray, a: np.ndarray, b: np.ndarray, r) -> np.ndarray:
    """Nearest positive hit distance of rays (P,) with one capsule (a, b (3,), r), or with one
    capsule per ray (a, b (P, 3), r (P,)); inf where none."""
    ba = b - a
    oa = ro - a
    baba = _dot(ba, ba)
    bard = _dot(rd, ba)
    baoa = _dot(oa, ba)
    rdoa = _dot(rd, oa)
    oaoa = _dot(oa, oa)
    qa = baba - bard * bard
    qb = baba * rdoa - baoa * bard
    qc = baba * oaoa - baoa * baoa - r * r * baba
    h = qb * qb - qa * qc
    t = np.full(rd.shape[0], np.inf)
    hit = h >= 0
    with np.errstate(divide="ignore", invalid="ignore"):
        tb = (-qb - np.sqrt(np.where(hit, h, 0.0))) / qa
        y = baoa + tb * bard
    body = hit & (y > 0) & (y < baba)
    t[body] = tb[body]
    # the end caps: spheres at a (y <= 0) or b (y >= baba)
    cap = hit & ~body
    oc = np.where((y <= 0)[:, None], oa, ro - b)
    b2 = np.sum(rd * oc, axis=-1)
    c2 = np.sum(oc * oc, axis=-1) - r * r
    h2 = b2 * b2 - c2
    capped = cap & (h2 > 0)
    t[capped] = -b2[capped] - np.sqrt(h2[capped])
    t[t <= 0] = np.inf
    return t


def box_t(ro: np.ndarray, rd: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    safe = np.where(np.abs(rd) < 1e-12, np.copysign(1e-12, rd), rd)
    inv = 1.0 / safe
    t0 = (lo - ro) * inv
    t1 = (hi - ro) * inv
    tmin = np.minimum(t0, t1).max(axis=-1)
    tmax = np.maximum(t0, t1).min(axis=-1)
    t = np.where((tmax >= np.maximum(tmin, 0.0)) & (tmin > 0), tmin, np.inf)
    return t


def ellipsoid_t(ro: np.ndarray, rd: np.ndarray, c: np.ndarray, radii: np.ndarray) -> np.ndarray:
    o = (ro - c) / radii
    d = rd / radii
    qa = np.sum(d * d, axis=-1)
    qb = d @ o
    qc = o @ o - 1.0
    h = qb * qb - qa * qc
    with np.errstate(invalid="ignore"):
        t = (-qb - np.sqrt(h)) / qa
    return np.where((h >= 0) & (t > 0), t, np.inf)


def cast_rays(ro: np.ndarray, rd: np.ndarray, caps: np.ndarray, solids: StaticSolids):
    """Cast rays from ``ro`` (3,) along unit ``rd`` (P, 3) into one posed body.

    Returns ``t`` (P,) hit distance (inf on background), ``label`` (P,) uint8 and
    ``prim`` (P,) int: the capsule index 0..6, ``PRIM_BOX``, ``PRIM_HEAD``, or -1.
    """
    p = rd.shape[0]
    ts = np.empty((N_CAPSULES + 2, p))
    for k in range(N_CAPSULES):
        ts[k] = capsule_t(ro, rd, caps[k, 0:3], caps[k, 4:7], caps[k, 3])
    ts[PRIM_BOX] = box_t(ro, rd, solids.box_min, solids.box_max)
    ts[PRIM_HEAD] = ellipsoid_t(ro, rd, solids.head_centre, solids.head_radii)
    prim = np.argmin(ts, axis=0)
    t = ts[prim, np.arange(p)]
    labels = np.concatenate([CAPSULE_LABELS, [Label.SHIRT, Label.FACE]]).astype(np.uint8)
    label = labels[prim]
    # sleeves: hits on an upper arm closer to the shoulder than sleeve_length
    with np.errstate(invalid="ignore"):  # background rays: inf * 0 on an axis-parallel ray; never read below
        hitp = ro + t[:, None] * rd
    for k in range(N_CAPSULES):
        sleeve = caps[k, 7]
        if sleeve <= -1.0e5:
            continue
        on = prim == k
        if not np.any(on):
            continue
        a, b = caps[k, 0:3], caps[k, 4:7]
        axis = (b - a) / np.linalg.norm(b - a)
        along = (hitp[on] - a) @ axis
        label[np.flatnonzero(on)[along < sleeve]] = Label.SHIRT
    background = ~np.isfinite(t)
    label[background] = Label.BACKGROUND
    prim[background] = -1
    return t, label, prim
