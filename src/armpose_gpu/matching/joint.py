"""Both arms matched together on the region they share: hands together, arms crossed (issue 16).

When the segmentation finds both arms in one region, splitting it and matching
each arm on its half cannot be right where one arm hides the other: the split
follows a guess of the pose. Here the two arms are scored together against the
whole shared region: the model image is the union of both arms' drawn bones
(6 segments, each arm's hidden stretches left out, score.wgsl ``pairs_main``),
graded as one, against the shared region graded as the input is.

The stage runs after the per-arm estimate (:meth:`JointStage.improve`):

1. candidates per arm: the per-arm estimate, the previous frame's arm, the
   ``MatchConfig.joint_candidates`` templates of that arm that score best
   against the shared region among its prefilter's candidates (by its part's
   box, the per-arm search's), and as many among its templates that lie
   within the shared region's box (the split that made the parts can give
   one arm the other's forearm);
2. every pair of one left and one right candidate, scored in one dispatch;
3. the best pair refined jointly (and, where it is another, the best pair of
   the candidates without those within the region's box): each step perturbs
   each joint of either arm (16 poses per arm, 32 in one dispatch, every pose
   scored with both arms), and takes the best one when it beats the current
   pose;
4. the last word: the refined pairs, the per-arm estimate and the next
   ``MatchConfig.joint_finalists`` pairs, rendered together (what one arm
   hides of the other left out), less the expected face, thinned and graded
   as the input is, and scored against the shared region
   (:meth:`JointStage.rendered_scores`). Drawn bones are a fast stand-in for
   the thinned render of one arm; for two arms in one region they are not:
   the thinned union has one skeleton where the arms overlap. On 41 contact
   frames the true pose scored better than the per-arm estimate in 24 by
   bones and in all 41 rendered.

The per-arm estimate is a finalist, so the result's rendered score is never
worse than the per-arm estimate's; it is the score both arms report. With
several cameras the same search runs over every view
(:func:`~.joint_views.improve_views`).
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from ..model.pose import ARM
from ..segmentation.regions import ArmInput
from .bone import bone_boxes, bone_segments, link_visibility
from .config import MatchConfig
from .prefilter import prefilter
from .refinement import perturbations
from .union import union_scores

__all__ = ["JointScorer", "JointStage", "refine_joint", "best_templates", "first_rows", "pair_up", "search_pairs"]


class JointScorer:
    """eq.(2) of both arms' bones together against one input, the region the arms share."""

    def __init__(self, camera, body, radius: int, scoring) -> None:
        self.camera = camera
        self.body = body
        self.radius = int(radius)
        self.scoring = scoring
        self.cut = None  # (H, W) bool: pixels the input leaves out (the expected face), or None
        self._held = None

    def hold_visibility(self, pose) -> None:
        """Draw every pose with the visible stretches of ``pose``'s arms (10,), until ``hold_visibility(None)``
        (as :meth:`BoneScorer.hold_visibility`: a refinement's perturbations move an arm by a few degrees)."""
        if pose is None:
            self._held = None
            return
        row = np.asarray(pose, dtype=np.float64)[None]
        self._held = link_visibility(self.camera, self.body, np.repeat(row, 2, axis=0), np.array([0, 1]))

    def set_input(self, shared: ArmInput) -> None:
        """The shared region's graded crop, as the input of both arms (the templates of either score on it)."""
        self.scoring.set_inputs([shared, shared])

    def segments(self, poses: np.ndarray) -> np.ndarray:
        """(N, 6, 2, 2): the left arm's visible bone, then the right's, of each pose, less their stretches
        inside :attr:`cut` (the expected face, which the shared region leaves out)."""
        n = len(poses)
        # both arms' bones in one call (one forward kinematics and one occlusion cast for both)
        both = np.concatenate([poses, poses])
        sides = np.repeat(np.array([0, 1], np.int64), n)
        held = None if self._held is None else np.repeat(self._held, n, axis=0)
        drawn = bone_segments(self.camera, self.body, both, sides, visible=held)
        seg = np.concatenate([drawn[:n], drawn[n:]], axis=1)
        return seg if self.cut is None else cut_segments(seg, self.cut)

    def score(self, poses) -> np.ndarray:
        """eq.(2) (N,) of each pose's two arms together against the shared region."""
        poses = np.atleast_2d(np.asarray(poses, dtype=np.float64))
        seg = self.segments(poses)
        boxes = bone_boxes(seg, self.radius, self.camera.image_size)
        return self.scoring.bones(seg, boxes, np.zeros(len(poses), np.int64), self.radius)


def cut_segments(segments: np.ndarray, mask: np.ndarray, samples: int = 17) -> np.ndarray:
    """``segments`` (N, k, 2, 2) less their stretches where ``mask`` (H, W) is set: each keeps the span from
    its first to its last of ``samples`` points outside the mask (a segment wholly inside becomes EMPTY)."""
    from ..reference.bone import EMPTY

    seg = np.array(segments, dtype=np.float64)
    a, b = seg[..., 0, :], seg[..., 1, :]
    real = a[..., 0] > EMPTY[0] / 2
    t = np.linspace(0.0, 1.0, samples)
    pts = a[..., None, :] + (b - a)[..., None, :] * t[:, None]  # (N, k, S, 2)
    h, w = mask.shape
    xi = np.clip(np.rint(pts[..., 0]).astype(np.int64), 0, w - 1)
    yi = np.clip(np.rint(pts[..., 1]).astype(np.int64), 0, h - 1)
    inside = mask[yi, xi] & (pts[..., 0] >= 0) & (pts[..., 0] < w) & (pts[..., 1] >= 0) & (pts[..., 1] < h)
    out = ~inside
    if out.all():
        return seg
    first = np.argmax(out, axis=-1)
    last = samples - 1 - np.argmax(out[..., ::-1], axis=-1)
    step = t[1] - t[0]
    t0 = np.where(first > 0, t[first] - step / 2, 0.0)
    t1 = np.where(last < samples - 1, t[last] + step / 2, 1.0)
    d = b - a
    seg[..., 0, :] = a + d * t0[..., None]
    seg[..., 1, :] = a + d * t1[..., None]
    gone = real & ~out.any(axis=-1)
    seg[gone] = EMPTY
    return seg


def refine_joint(scorer: JointScorer, start: np.ndarray, score: float, config: MatchConfig, limits):
    """Section 2.6 on both arms at once: each step scores 16 perturbations of either arm (32 poses, both
    arms drawn in each) and takes the best when it beats the current pose; without one, the steps shrink.
    Returns (pose, score, iterations)."""
    pose = np.array(start, dtype=np.float64)
    best = float(score)
    steps = np.array([config.shoulder_step, config.elbow_step], dtype=np.float64)
    done = 0
    for _ in range(config.refine_iterations):
        cands = np.concatenate([perturbations(pose, s, steps[0], steps[1], limits) for s in (0, 1)])
        sc = scorer.score(cands)
        done += 1
        k = int(np.argmin(sc))
        if sc[k] < best - 1e-7:
            best = float(sc[k])
            pose = cands[k].copy()
        else:
            steps *= config.step_shrink
            if steps[0] < config.min_step_fraction * config.shoulder_step:
                break
    return pose, best, done


class JointStage:
    """One view's joint matching (see the module docstring): its scorer shares the view's library atlas."""

    def __init__(self, view, backend, config: MatchConfig, limits) -> None:
        self.view = view
        self.backend = backend
        self.config = config
        self.limits = limits
        radius = view.segmenter.params.grade_radius
        scoring = backend.scoring(view.library, share=view.scoring)  # the view's atlas, inputs of its own
        self.scorer = JointScorer(view.work_camera, view.body, radius, scoring)

    def applies(self, seg, inputs) -> bool:
        """The arms share a region and both are matched on it (each given its part, a best effort)."""
        return seg.shared is not None and all(a.usable for a in inputs)

    def improve(self, pose: np.ndarray, previous, seg, inputs, use_prefilter: bool = True):
        """The best pose of both arms together, from ``pose`` (the per-arm estimate), ``previous`` (or None)
        and the templates; returns (pose, joint score, iterations, milliseconds)."""
        t0 = time.perf_counter()
        shared = self.set_shared(seg)
        if shared is None:
            return None
        per_arm = first_rows(pose, previous)
        rows, inside = self.shared_candidates(inputs, use_prefilter, shared)
        for s in (0, 1):
            per_arm[s] += rows[s]
        first = [list(r) for r in per_arm]  # the first set: without the templates within the region's box
        for s in (0, 1):
            per_arm[s] += inside[s]
        pairs = pair_up(pose, per_arm)
        of_first = pairs_of(per_arm, first)
        # the last word is the rendered union's, the model the bones stand for
        out, score, iterations = search_pairs(
            self.scorer,
            pairs,
            pose,
            lambda p: self.rendered_scores(p, shared),
            self.config,
            self.limits,
            first=of_first,
        )
        return out, score, iterations, (time.perf_counter() - t0) * 1e3

    def set_shared(self, seg) -> ArmInput | None:
        """The shared region of ``seg``, graded as the input is, set as the joint scorer's input (the
        expected face cut from the bones, as the region leaves it out); None where it grades to nothing."""
        shared = self.view.segmenter.region_input(seg.shared)
        if shared is None:
            return None
        self.scorer.set_input(shared)
        self.scorer.cut = self.view.segmenter.projected.face_mask  # the shared region leaves the face out
        return shared

    def shared_candidates(
        self, inputs, use_prefilter: bool = True, shared: ArmInput | None = None
    ) -> tuple[list, list]:
        """Per arm the ``MatchConfig.joint_candidates`` template poses (arm rows, (5,) each) of this view's
        library that score best against the shared region (set by :meth:`set_shared`), from each
        arm's prefilter candidates (its part's bounding box); and, with ``shared`` (that region's input),
        as many more per arm from its templates that lie within the region's box (:func:`contained`):
        (per arm rows, per arm more rows), all in one submit.

        The part's box comes from a split that can be wrong: a forearm that crosses to the other arm's
        elbow goes to that arm, and its prefilter then passes almost no template of the other arm as it
        is (on a held-out stretch 0-3 of 107-254 had the wrist within 8 px, ranked 38-101), while among
        the templates within the region's box they rank 2-9."""
        job = (self.view, self.scorer.scoring, [0, 1], inputs)
        if shared is None or not use_prefilter:
            return best_templates([job], self.config, self.backend, use_prefilter)[0], [[], []]
        lib = self.view.library
        parts = [prefilter(lib, s, inputs[s].bbox, self.config)[0] for s in (0, 1)]
        inside = [contained(lib, s, shared.bbox) for s in (0, 1)]
        both = (self.view, self.scorer.scoring, [0, 1, 0, 1], [*inputs, *inputs])  # one submit for both sets
        got = best_templates([both], self.config, self.backend, candidates=[parts + inside])[0]
        return got[:2], got[2:]

    def rendered_scores(self, poses: np.ndarray, shared: ArmInput) -> np.ndarray:
        """eq.(2) of each pose's two arms rendered together (what one arm hides of the other left out), less
        the expected face, thinned and graded as the input is, against the shared region ``shared``."""
        params = self.view.segmenter.params
        size = self.view.work_camera.image_size
        boxes = bone_boxes(self.scorer.segments(poses), params.margin + params.grade_radius, size)
        cut = self.view.segmenter.projected.face_mask
        return union_scores(self.view, self.backend, poses, (0, 1), shared, boxes, cut=cut)


def best_templates(
    jobs: list, config: MatchConfig, backend=None, use_prefilter: bool = True, candidates: list | None = None
) -> list:
    """Per job (view, scoring, arms, inputs) and arm of its ``arms``, the ``config.joint_candidates`` template
    poses (arm rows, (5,) each) of the view's library that score best on ``scoring``'s input of that arm,
    from the arm's prefilter candidates (the bounding box of ``inputs[s]``), or from ``candidates[j][i]``
    (template indices) for job j's i-th arm; every job in one submit with ``backend``
    (:meth:`~armpose_gpu.backend.Backend.templates_of_views`)."""
    cands = candidates or [
        [prefilter(view.library, s, inputs[s].bbox, config, enabled=use_prefilter)[0] for s in arms]
        for view, _, arms, inputs in jobs
    ]
    runs = [(scoring, c, arms) for (_, scoring, arms, _), c in zip(jobs, cands)]
    scores = backend.templates_of_views(runs) if backend is not None else [sc.templates(c, a) for sc, c, a in runs]
    out = []
    for (view, _, arms, _), job_cands, job_scores in zip(jobs, cands, scores):
        lib, rows, start = view.library, [], 0
        for s, c in zip(arms, job_cands):
            sc = job_scores[start : start + len(c)]
            start += len(c)
            best = np.argsort(sc, kind="stable")[: config.joint_candidates]
            rows.append([lib.poses[lib.pose_index[c[i]], ARM[s]] for i in best])
        out.append(rows)
    return out


CONTAINED_MARGIN = 4  # px: a template's box may reach this far past the shared region's (graded) box


def contained(library, s: int, bbox, margin: int = CONTAINED_MARGIN) -> np.ndarray:
    """Indices of arm ``s``'s templates whose (graded) box lies within ``bbox`` grown by ``margin``: the arm
    wholly inside a region the arms share."""
    b = library.bbox
    x0, y0, x1, y1 = bbox
    keep = (library.arm == s) & (b[:, 0] >= x0 - margin) & (b[:, 1] >= y0 - margin)
    keep &= (b[:, 2] <= x1 + margin) & (b[:, 3] <= y1 + margin)
    return np.flatnonzero(keep)


def first_rows(pose: np.ndarray, previous) -> list:
    """Per arm the first candidate rows of a pair search: the per-arm estimate ``pose``'s arm, then the
    previous frame's (``previous``, or None)."""
    return [[pose[ARM[s]]] + ([previous[ARM[s]]] if previous is not None else []) for s in (0, 1)]


def search_pairs(scorer, pairs: np.ndarray, pose: np.ndarray, last_word, config: MatchConfig, limits, first=None):
    """The pairs' search: ``pairs`` (from :func:`pair_up`, the first being the per-arm estimate ``pose``)
    scored by ``scorer`` in one call, the best refined on both arms (:func:`refine_joint`, its occlusion
    held), and the last word ``last_word(poses)`` (N,) among the refined pair, ``pose`` and the next
    ``config.joint_finalists`` pairs. ``first`` (N,) bool: the pairs of the first candidate set (the
    per-arm estimate, the previous pose, the part-prefiltered templates); where the best pair is not
    one of them, the best of them is refined too and is a finalist (a pair of the templates within the
    region's box that bones rank first can render worse than the refinement the first set would give).
    Returns (pose, its last-word score, iterations)."""
    sc = scorer.score(pairs)
    best = int(np.argmin(sc))
    seeds = [best]
    if first is not None and first.any() and not first[best]:
        seeds.append(int(np.flatnonzero(first)[np.argmin(sc[first])]))  # the first set's best, refined too
    refined, iterations = [], 0
    for k in seeds:
        scorer.hold_visibility(pairs[k])
        try:
            out, _, done = refine_joint(scorer, pairs[k], float(sc[k]), config, limits)
        finally:
            scorer.hold_visibility(None)
        refined.append(out)
        iterations += done
    order = [k for k in np.argsort(sc, kind="stable") if k not in seeds]
    finalists = np.concatenate(
        [
            np.array(refined[:1]),
            np.asarray(pose, np.float64)[None],
            pairs[order[: config.joint_finalists]],
            np.array(refined[1:]).reshape(-1, pairs.shape[1]),
        ]
    )
    final = last_word(finalists)
    k = int(np.argmin(final))
    return finalists[k], float(final[k]), iterations


def pair_up(pose: np.ndarray, per_arm: list) -> np.ndarray:
    """(N, 10): ``pose`` with every pair of one left and one right arm row of ``per_arm`` (two lists of
    (5,) rows; duplicates dropped), left-major; the first rows of both lists give the first pair."""
    per_arm = [_unique_rows(rows) for rows in per_arm]
    pairs = np.tile(np.asarray(pose, dtype=np.float64), (len(per_arm[0]) * len(per_arm[1]), 1))
    for i, (a, b) in enumerate(itertools.product(per_arm[0], per_arm[1])):
        pairs[i, ARM[0]] = a
        pairs[i, ARM[1]] = b
    return pairs


def pairs_of(per_arm: list, subset: list) -> np.ndarray:
    """(N,) bool over :func:`pair_up`'s pairs of ``per_arm``: the pairs both of whose rows are among the
    first rows of ``subset`` (per arm a leading part of ``per_arm``'s list), in pair_up's order."""
    counts = [len(_unique_rows(rows)) for rows in subset]
    n_left, n_right = (len(_unique_rows(rows)) for rows in per_arm)
    left, right = np.divmod(np.arange(n_left * n_right), n_right)  # left-major, as pair_up
    return (left < counts[0]) & (right < counts[1])


def _unique_rows(rows: list) -> list:
    out: list = []
    for r in rows:
        if not any(np.array_equal(r, o) for o in out):
            out.append(np.asarray(r, dtype=np.float64))
    return out
