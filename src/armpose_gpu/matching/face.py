"""An arm on the face (a hand on the cheek or the chin, an arm raised across the face), matched with the
face in the model (issue 16).

Where one arm's skin joins the face in one region, the segmentation gives that arm, as a best effort,
the region's part outside the expected face (:func:`~armpose_gpu.segmentation.assignment.take_face_away`),
and the per-arm search and refinement match it there. A hand that lies on the face is cut away with
the face, so a pose that puts it there is charged for a hand the part does not have: of 24 poses with a
hand on the face (capsule scene, one camera), the drawn bones scored the truth better than the per-arm
estimate in only 4, and on the accuracy benchmark's 24 such poses the wrist was 14-15 px off (median).
Matched on the whole region instead, face and all, with the arm alone as the model, the truth won, but
on the held-out motion the face pulled some arms onto it (a wrist 2 -> 78 px).

So the face belongs to the model here. After the per-arm estimate (:meth:`FaceStage.improve`):

1. the whole region, face included, graded as the input is;
2. more candidates of the arm: the ``MatchConfig.face_candidates`` templates that score best on the
   whole region (among the part's prefilter candidates and the templates that lie within the region's
   box), the previous frame's arm and the per-arm estimate, each refined on the whole region, all side
   by side in one submit;
3. the last word, among the per-arm estimate and the ``MatchConfig.face_finalists`` refined
   candidates that the drawn bones rank best: each one's arm rendered together with the model's face
   and neck as seen (an arm in front of the face hides it, and what it hides stays skin), thinned and
   graded as the input is, and scored against the whole region (:func:`~.union.union_scores`). The
   best is kept, or, with a previous frame's arm, of the finalists that score about as well as the
   best (``TIE_RATIO``, ``TIE``), the one nearest it; the arm reports its score.

It runs with the drawn-bone refinement (``MatchConfig.refine_model="bone"``, the default) and one
camera; with several cameras each view matches such an arm on its part, as before.
"""

from __future__ import annotations

import time

import numpy as np

from ..model.pose import ARM, forward_kinematics
from ..segmentation.config import Status
from ..segmentation.regions import ArmInput
from .bone import bone_boxes, bone_segments
from .config import MatchConfig
from .joint import contained
from .prefilter import prefilter
from .union import union_scores

__all__ = ["FaceStage", "face_side"]

# the finalists that score about as well as the best are told apart by the motion: one camera's
# silhouette does not tell a forearm toward the camera from one away from it, and the finalists that
# fit the region about equally differ most in that depth. On the 40 held-out arm-frames on the face
# (tracking; capsule scene, mesh body, slim mesh body) the elbow-angle median was 7.9, 9.8, 10.7 degrees
# before the stage, 10.2, 11.5, 9.0 with the best finalist alone, and 7.9, 8.8, 8.4 with this band
# (the wrist 2D p90 13.2, 13.2, 11.8 px before, 8.9, 8.1, 9.7 now). Without a previous arm the best is
# kept: the per-arm estimate kept among equals left the arm on the face at 3.8-6.4 px (median, 24
# poses) against 3.0-4.4 (docs/benchmarks.md, "the face in the model")
TIE_RATIO = 1.25
TIE = 0.01


def face_side(seg, inputs) -> int | None:
    """The arm merged with the face alone, matched as a best effort on the face region's part outside the
    expected face (the other arm not in that region), or None."""
    if seg.face is None or seg.shared is not None:
        return None
    for s in (0, 1):
        a, other = inputs[s], inputs[1 - s]
        if a.status == Status.MERGED and a.best_effort and a.usable and other.status != Status.MERGED:
            return s
    return None


class FaceStage:
    """One view's matching of an arm on the face (see the module docstring)."""

    def __init__(self, view, backend, config: MatchConfig, limits) -> None:
        self.view = view
        self.backend = backend
        self.config = config
        self.limits = limits
        projected = view.segmenter.projected
        self.face = projected.face_seen  # (H, W) bool: the model's face and neck as seen, arms hanging
        ys, xs = np.nonzero(self.face)
        # the window the face needs in a rendered model image; none where the model's face is not seen
        self.face_box = np.array([[xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]] if len(xs) else np.zeros((0, 4)))

    def applies(self, seg, inputs) -> bool:
        return face_side(seg, inputs) is not None

    def improve(self, pose: np.ndarray, previous, seg, inputs, use_prefilter: bool = True):
        """The arm on the face matched with the face in the model, from ``pose`` (the per-arm estimate),
        ``previous`` (or None) and the templates. ``inputs``: the view's arm inputs, set in its scoring
        (as the estimate leaves them; so they are again on return). Returns (pose, the arm, its score,
        iterations (2,), milliseconds), or None where no arm is on the face alone or the region grades
        to nothing."""
        from .refinement import refine_views_from

        t0 = time.perf_counter()
        s = face_side(seg, inputs)
        view, config = self.view, self.config
        whole = None if s is None else view.segmenter.region_input(seg.face, s)
        if whole is None:
            return None
        on_whole = list(inputs)
        on_whole[s] = whole
        lib = view.library
        cands = prefilter(lib, s, inputs[s].bbox, config, enabled=use_prefilter)[0]
        cands = np.union1d(cands, contained(lib, s, whole.bbox))
        view.scoring.set_inputs(on_whole)  # the templates and the refinement score on the whole region
        try:
            sc = view.scoring.templates([cands], [s]) if len(cands) else np.zeros(0)
            best = cands[np.argsort(sc, kind="stable")[: config.face_candidates]]
            rows = [pose[ARM[s]]] + ([previous[ARM[s]]] if previous is not None else [])
            rows += [lib.poses[lib.pose_index[k], ARM[s]] for k in best]
            starts = np.tile(np.asarray(pose, dtype=np.float64), (len(rows), 1))
            for i, r in enumerate(rows):
                starts[i, ARM[s]] = r
            sees = np.zeros((1, 2), dtype=bool)
            sees[0, s] = True
            refined = refine_views_from([view], sees, starts, [on_whole], config, self.backend)
        finally:
            view.scoring.set_inputs(inputs)
        # the rendered model judges the per-arm estimate and the refined starts that the bones rank best
        order = np.argsort([float(np.asarray(r[1])[s]) for r in refined], kind="stable")[: config.face_finalists]
        more = np.array([refined[i][0] for i in order], dtype=np.float64).reshape(-1, len(pose))
        finalists = np.concatenate([np.asarray(pose, np.float64)[None], more])
        final = self.rendered_scores(finalists, s, whole)
        k = int(np.argmin(final)) if previous is None else self.choose(finalists, final, s, previous)
        iterations = np.zeros(2, dtype=int)
        iterations[s] = int(sum(np.asarray(r[2])[s] for r in refined))
        out = np.array(pose, dtype=np.float64)
        out[ARM[s]] = finalists[k, ARM[s]]
        return out, s, float(final[k]), iterations, (time.perf_counter() - t0) * 1e3

    def choose(self, finalists: np.ndarray, final: np.ndarray, s: int, near: np.ndarray) -> int:
        """The finalist to keep: of those that score within TIE_RATIO x the best score + TIE, the one whose
        arm ``s`` has its elbow and wrist nearest to ``near``'s (the previous frame's pose)."""
        band = np.flatnonzero(final <= TIE_RATIO * float(final.min()) + TIE)
        if len(band) == 1:
            return int(band[0])
        j = forward_kinematics(self.view.body, np.vstack([near[None], finalists[band]]))[:, s, 1:3]
        d = np.linalg.norm(j[1:] - j[0], axis=-1).sum(axis=1)
        return int(band[np.argmin(d)])

    def rendered_scores(self, poses: np.ndarray, s: int, whole: ArmInput) -> np.ndarray:
        """eq.(2) of each pose's arm ``s`` rendered together with the model's face and neck as seen,
        thinned and graded as the input is, against the face region ``whole`` (face included)."""
        poses = np.atleast_2d(np.asarray(poses, dtype=np.float64))
        params = self.view.segmenter.params
        size = self.view.work_camera.image_size
        seg = bone_segments(self.view.work_camera, self.view.body, poses, np.full(len(poses), s))
        boxes = bone_boxes(seg, params.margin + params.grade_radius, size)
        boxes = np.vstack([boxes, self.face_box])
        return union_scores(self.view, self.backend, poses, (s,), whole, boxes, add=self.face)
