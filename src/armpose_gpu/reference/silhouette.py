"""NumPy reference of the silhouette kernel (shaders/silhouette.wgsl).

Each pixel centre casts a ray from the camera centre; the nearest solid hit
decides the pixel's :class:`~armpose_gpu.model.solids.Label`. This is exact under
perspective for the capsule/box/ellipsoid body of :mod:`armpose_gpu.model.solids`:
an arm is hidden wherever the torso, the head or the other arm is in front of it.
"""

from __future__ import annotations

import numpy as np

from ..camera.camera import Camera
from ..model.body import BodyModel
from ..model.raycast import PRIM_BOX, PRIM_HEAD, cast_rays
from ..model.solids import Label, capsules, static_solids

__all__ = ["render_labels", "cast_rays", "PRIM_BOX", "PRIM_HEAD"]


def render_labels(
    camera: Camera,
    body: BodyModel,
    poses,
    *,
    size: tuple[int, int],
    offsets=None,
) -> np.ndarray:
    """Label images ``(N, h, w)`` uint8 of posed bodies.

    ``camera`` projects to the working resolution; pixels outside its
    ``image_size`` (if set) are background. Each pose renders the window
    of ``size = (w, h)`` pixels whose top-left pixel is ``offsets[i] = (x0, y0)``
    (default: the image's top-left corner).
    """
    caps = capsules(body, poses)
    n = len(caps)
    w, h = int(size[0]), int(size[1])
    offs = np.zeros((n, 2), dtype=np.int64) if offsets is None else np.asarray(offsets, dtype=np.int64).reshape(n, 2)
    solids = static_solids(body)
    ro = camera.center
    out = np.empty((n, h, w), dtype=np.uint8)
    for i in range(n):
        x0, y0 = int(offs[i, 0]), int(offs[i, 1])
        rd = camera.pixel_rays(w, h, x0, y0).reshape(-1, 3)
        _, label, _ = cast_rays(ro, rd, caps[i], solids)
        out[i] = label.reshape(h, w)
        if camera.image_size is not None:  # pixels outside the image are background
            iw, ih = camera.image_size
            ys, xs = np.mgrid[y0 : y0 + h, x0 : x0 + w]
            out[i][(xs < 0) | (ys < 0) | (xs >= iw) | (ys >= ih)] = Label.BACKGROUND
    return out
