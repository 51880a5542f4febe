"""The fit's score: eq.(2) of the drawn bones of many frames' poses, for many bodies, in one submit a step.

A :class:`FrameSet` holds the frames the fit uses, each with its pose and, per
view, its graded arm inputs in a :class:`~armpose_gpu.backend.Scoring` of its
own. :meth:`FrameSet.refine` is the matcher's refinement (paper 2.6,
:func:`armpose_gpu.matching.refinement.perturbations`) run on every frame at
once and for several trial bodies at once: a step's perturbations of all
frames, arms and bodies are drawn on the host and scored in one submit
(``Backend.bones_of_views``, one job per frame and view). An arm's score is
the mean over the views that found it, as the matcher's.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..matching.bone import START_RADII, bone_boxes, bone_segments, link_visibility
from ..matching.refinement import perturbations
from ..model.body import BodyModel
from ..model.pose import ARM, JointLimits

__all__ = ["FitFrame", "FrameSet", "SKIN_START_RADII", "drawn_body"]

# where the thinned skeleton of an arm's skin begins, in upper-arm radii past the sleeve's end. The
# labeling's dilation pushes the skin's flat cut back over the sleeve by its radius, and thinning ends
# the skeleton about the dilated half-width from the cut: one radius past the sleeve's end in all.
# The matcher's bone (matching.bone.START_RADII, 0.5) was chosen for the wrist's error, not the
# sleeve's; scored with it, the true body's sleeve fits 2-3 cm long (16 frames of the guided sequence).
SKIN_START_RADII = 1.0


def drawn_body(body: BodyModel) -> BodyModel:
    """The body whose drawn bone (matching.bone) begins where ``body``'s thinned skin does."""
    shift = (SKIN_START_RADII - START_RADII) * body.upper_arm_radius
    sleeve = min(body.sleeve_length + shift, 0.85 * body.upper_arm_length)
    return dataclasses.replace(body, sleeve_length=sleeve)


@dataclass
class FitFrame:
    """One frame of the fit: where it was in the sequence, its pose, and per view its arm inputs."""

    index: int
    pose: np.ndarray  # (10,)
    arms: list  # per view: [left ArmInput, right ArmInput]
    faces: list  # per view: the face Region, or None
    sees: np.ndarray  # (V, 2) bool: the view found the arm (alone in its region)


class FrameSet:
    """The fit's frames on one backend; ``cameras``: each view's working camera, ``radius``: the grade's."""

    def __init__(self, frames: list[FitFrame], cameras: list, backend, share, params, limits: JointLimits):
        self.frames = frames
        self.cameras = cameras
        self.backend = backend
        self.params = params  # the chain's (ChainParams of the working resolution)
        self.radius = int(params.grade_radius)
        self.limits = limits
        # (K, V) scorings, each holding one frame's inputs of one view
        self.scorings = []
        for f in frames:
            row = []
            for v in range(len(cameras)):
                sc = backend.scoring(share=share)
                sc.set_inputs(f.arms[v])
                row.append(sc)
            self.scorings.append(row)
        self.sees = np.array([f.sees for f in frames])  # (K, V, 2)
        self.active = self.sees.any(axis=1)  # (K, 2) the arms the fit uses

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def poses(self) -> np.ndarray:
        return np.array([f.pose for f in self.frames])

    def score(self, bodies: list[BodyModel], poses: np.ndarray) -> np.ndarray:
        """(T, K, 2) eq.(2) of every frame's arms in ``poses`` (T, K, 10) for each body (NaN where unused)."""
        rows, sides, owner = [], [], []
        for t in range(len(bodies)):
            for k in range(len(self.frames)):
                for s in (0, 1):
                    if self.active[k, s]:
                        rows.append(poses[t, k])
                        sides.append(s)
                        owner.append((t, k, s))
        out = np.full((len(bodies), len(self.frames), 2), np.nan)
        if rows:
            sc = self._score_rows(bodies, np.array(rows), np.array(sides), np.array(owner), poses)
            for (t, k, s), v in zip(owner, sc):
                out[t, k, s] = v
        return out

    def chain_score(self, bodies: list[BodyModel], poses: np.ndarray) -> np.ndarray:
        """(T, K, 2) eq.(2) of every frame's arms in ``poses`` (T, K, 10) rendered, thinned and graded as the
        templates are (the exact model of the input's skeleton, several times the drawn bone's cost):
        one submit per frame, view and body, the mean over the views that see the arm (NaN where unused)."""
        from ..matching.scorers import PoseScorer
        from ..templates.renderer import ModelImageRenderer

        out = np.zeros((len(bodies), len(self.frames), 2))
        for v, camera in enumerate(self.cameras):
            renderers = [ModelImageRenderer(camera, b, self.params, backend=self.backend) for b in bodies]
            for k in range(len(self.frames)):
                sides = [s for s in (0, 1) if self.sees[k, v, s]]
                if not sides:
                    continue
                for t, r in enumerate(renderers):
                    sc = PoseScorer(r, self.scorings[k][v]).score(np.tile(poses[t, k], (len(sides), 1)), sides)
                    out[t, k, sides] += sc
        counts = self.sees.sum(axis=1)  # (K, 2)
        out /= np.where(counts > 0, counts, 1)[None]
        out[:, ~self.active] = np.nan
        return out

    def refine(
        self,
        bodies: list[BodyModel],
        poses: np.ndarray,
        iterations: int,
        shoulder_step: float,
        elbow_step: float,
        shrink: float = 0.5,
    ):
        """The refinement of every frame's active arms for each body, from ``poses`` (T, K, 10): a step
        scores 16 perturbations per arm (the first step the start too) in one submit; an arm that finds
        nothing better halves its steps. Returns (poses (T, K, 10), scores (T, K, 2))."""
        poses = np.array(poses, dtype=np.float64)
        n_t, n_k = poses.shape[:2]
        best = np.full((n_t, n_k, 2), np.inf)
        steps = np.empty((n_t, n_k, 2, 2))
        steps[..., 0] = shoulder_step
        steps[..., 1] = elbow_step
        start = poses.copy()  # what hides each arm: found once, at the start
        for it in range(iterations):
            rows, sides, owner = [], [], []
            for t in range(n_t):
                for k in range(n_k):
                    for s in (0, 1):
                        if not self.active[k, s]:
                            continue
                        p = perturbations(poses[t, k], s, steps[t, k, s, 0], steps[t, k, s, 1], self.limits)
                        if it == 0:
                            p = np.concatenate([poses[t, k][None], p])
                        rows.append(p)
                        sides.append(np.full(len(p), s))
                        owner.append(np.repeat([[t, k, s]], len(p), axis=0))
            if not rows:
                break
            rows, sides, owner = np.concatenate(rows), np.concatenate(sides), np.concatenate(owner)
            sc = self._score_rows(bodies, rows, sides, owner, start)
            per = 17 if it == 0 else 16
            for j in range(0, len(rows), per):
                t, k, s = owner[j]
                block = sc[j : j + per]
                if it == 0:
                    best[t, k, s] = block[0]
                    block, first = block[1:], j + 1
                else:
                    first = j
                i = int(np.argmin(block))
                if block[i] < best[t, k, s] - 1e-7:
                    best[t, k, s] = block[i]
                    poses[t, k, ARM[s]] = rows[first + i, ARM[s]]
                else:
                    steps[t, k, s] *= shrink
        best[:, ~self.active] = np.nan
        return poses, best

    def _score_rows(self, bodies, rows, sides, owner, held) -> np.ndarray:
        """eq.(2) of ``rows`` (M, 10), arm ``sides`` (M,), of trial ``owner[:, 0]`` and frame ``owner[:, 1]``,
        with the visible stretches of the arms in ``held[t, k]``: the mean over the views that see the arm."""
        n_v = len(self.cameras)
        total = np.zeros(len(rows))
        count = np.zeros(len(rows))
        per_view = []
        drawn = [drawn_body(b) for b in bodies]
        for camera in self.cameras:
            segs = np.empty((len(rows), 3, 2, 2))
            for t, body in enumerate(drawn):
                on = owner[:, 0] == t
                if not on.any():
                    continue
                frames_t = np.unique(owner[on, 1])
                vis = link_visibility(
                    camera, body, np.repeat(held[t, frames_t], 2, axis=0), np.tile([0, 1], len(frames_t))
                ).reshape(len(frames_t), 2, 3, 2)
                where = np.searchsorted(frames_t, owner[on, 1])
                visible = vis[where, sides[on]]
                segs[on] = bone_segments(camera, body, rows[on], sides[on], visible=visible)
            per_view.append(segs)
        jobs, index = [], []
        for k in range(len(self.frames)):
            for v in range(n_v):
                sel = np.flatnonzero((owner[:, 1] == k) & self.sees[k, v, sides])
                if not len(sel):
                    continue
                seg = per_view[v][sel]
                boxes = bone_boxes(seg, self.radius, self.cameras[v].image_size)
                jobs.append((self.scorings[k][v], seg, boxes, sides[sel], self.radius))
                index.append(sel)
        for sel, sc in zip(index, self.backend.bones_of_views(jobs)):
            total[sel] += sc
            count[sel] += 1
        return total / np.maximum(count, 1)
