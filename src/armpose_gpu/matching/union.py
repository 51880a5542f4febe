"""The rendered model of a region that holds more than one arm alone: eq.(2) of the union of what the
model shows there, thinned and graded as the input is (the last word of matching.joint and matching.face).

Drawn bones are a fast stand-in for the thinned render of one arm; for a region that holds two arms,
or an arm and the face, they are not: the thinned union has one skeleton where the parts meet.
"""

from __future__ import annotations

import numpy as np

from ..model.solids import Label

__all__ = ["union_scores"]

ARM_LABELS = (int(Label.LEFT), int(Label.RIGHT))


def union_scores(view, backend, poses: np.ndarray, sides, target, boxes: np.ndarray, *, add=None, cut=None):
    """(N,) eq.(2) of each pose's union against ``target`` (a graded input): the skin of the arms
    ``sides`` (what one part hides of another left out), with the pixels of ``add`` ((H, W) bool,
    the model's face) and without those of ``cut`` ((H, W) bool, the expected face), rendered in
    one window that holds ``boxes`` (M, 4) and the target's box, thinned and graded as the input is."""
    from ..reference.score import cross_term, eq2, sum_sq
    from ..templates.chain import crop_nonzero

    params = view.segmenter.params
    w, h = view.work_camera.image_size
    x0, y0 = np.minimum(boxes[:, :2].min(axis=0), target.bbox[:2]) - params.margin
    x1, y1 = np.maximum(boxes[:, 2:].max(axis=0), target.bbox[2:]) + params.margin
    x0, y0, x1, y1 = max(int(x0), 0), max(int(y0), 0), min(int(x1), w), min(int(y1), h)
    n, k = len(poses), len(sides)
    every = np.concatenate([poses] * k)
    labels = np.repeat([ARM_LABELS[s] for s in sides], n)
    offsets = np.tile([x0, y0], (k * n, 1))
    masks = backend.label_masks(view.work_camera, view.body, every, labels, offsets, (x1 - x0, y1 - y0))
    union = masks[:n]
    for i in range(1, k):
        union = union | masks[i * n : (i + 1) * n]
    if add is not None:
        union = union | add[None, y0:y1, x0:x1]
    if cut is not None:
        union = union & ~cut[None, y0:y1, x0:x1]
    graded = backend.graded_chain(union, dilate_radius=params.dilate_radius, grade_radius=params.grade_radius)
    out = np.ones(n)
    for i, g in enumerate(graded):
        crop = crop_nonzero(g, x0, y0)
        if crop.image.size:
            cross = cross_term(target.graded, target.bbox, crop.image, crop.bbox)
            out[i] = eq2(cross, target.sum_p2, sum_sq(crop.image))
    return out
