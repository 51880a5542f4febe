"""Both arms matched together over several views, where some view sees them in one region (issue 15, 16).

With several cameras the arms that cross in front of the body are often one
region in one view and two in another. The per-arm match splits the shared
region by a guess of the pose (the previous frame's), and scores each arm on
its half; the split follows the guess, so the truth scores worse there than a
wrong pose that made the split (on the 68 front + 45-degree frames of the
accuracy benchmark where a view has a shared region, the true arm's eq.(2) in
such a view is 0.5-0.7 where the wrong estimate's is 0.1-0.3).

Here a pose of both arms is scored over all the views at once
(:class:`ViewsJointScorer`): a view whose arms share a region scores both arms'
drawn bones together against that region (its :class:`~.joint.JointScorer`,
the face cut), a view that sees an arm alone scores that arm on its own input
(the view's tracking scorer). The search is the one-view stage's
(:mod:`.joint`): each arm's candidates (the per-arm estimate, the previous
frame's arm, and each view's best templates of it) paired and scored in one
submit, the best pair refined on both arms, and the last word among the
refined pair, the per-arm estimate and the next pair has each shared view's
union rendered (:meth:`ViewsJointScorer.final_scores`), as with one view. The
per-arm estimate is a finalist, so the result never scores worse than it.

The rendered last word is for the hands together: on the 53 front +
45-degree frames where the arms touch, with tracking, it took the left wrist's
median in view 0 from 8.4 to 5.1 px (clean scene; 5.7 per arm) and 5.7 to 4.4
px (mesh body; 5.7 per arm), while on all 192 frames the figures moved within
0.6 degrees either way.
"""

from __future__ import annotations

import time

import numpy as np

from .bone import bone_boxes
from .config import MatchConfig
from .joint import best_templates, first_rows, pair_up, search_pairs
from .multiview import HIDDEN_WEIGHT, missing_views

__all__ = ["ViewsJointScorer", "shared_views", "improve_views"]

# a view whose arms share a region stands for both arms: its joint score counts twice
SHARED_WEIGHT = 2.0


def shared_views(views: list, segs: list, inputs: list) -> list:
    """The views whose arms share a region and are both matched on it (each given its part)."""
    return [
        v
        for v, (view, seg) in enumerate(zip(views, segs))
        if view.joint is not None and view.joint.applies(seg, inputs[v])
    ]


class ViewsJointScorer:
    """eq.(2) of both arms over several views, one number per pose: the weighted mean of each shared
    view's joint score (both arms against the shared region, weight :data:`SHARED_WEIGHT`) and each
    other view's per-arm scores (on its own inputs, weight 1 each).

    ``shared[v]``: view ``v``'s shared region (graded ArmInput) or None; ``sees`` (V, 2): the views whose
    input of an arm counts where they do not share a region (their scorings hold those inputs already);
    ``missing[s]``: the views that found no region of arm ``s`` where its joints fall in their image,
    which count against a pose that shows them the arm as :func:`~.multiview.prefer_hidden` counts
    them (``HIDDEN_WEIGHT`` x the bone fraction they would see, halved: the mean over the two arms).
    """

    def __init__(self, views: list, shared: list, sees, backend=None, missing=None) -> None:
        self.views = views
        self.shared = shared
        self.sees = np.asarray(sees, dtype=bool)
        self.backend = backend
        self.missing = missing if missing is not None else [[], []]
        self.alone = [
            [] if shared[v] is not None else [s for s in (0, 1) if self.sees[v, s]] for v in range(len(views))
        ]
        self.weight = sum(SHARED_WEIGHT for s in shared if s is not None) + sum(len(a) for a in self.alone)

    def hold_visibility(self, pose) -> None:
        for v, view in enumerate(self.views):
            if self.shared[v] is not None:
                view.joint.scorer.hold_visibility(pose)
            elif self.alone[v]:
                view.track_scorer.hold_visibility(pose)

    def _jobs(self, poses: np.ndarray, shared: bool = True) -> list:
        """(view, job) per view that scores, a job for Backend.bones_of_views (``shared`` False: the views
        without a shared region only)."""
        n = len(poses)
        out = []
        for v, view in enumerate(self.views):
            if self.shared[v] is not None and not shared:
                continue
            if self.shared[v] is not None:
                js = view.joint.scorer
                seg = js.segments(poses)
                boxes = bone_boxes(seg, js.radius, js.camera.image_size)
                out.append((v, (js.scoring, seg, boxes, np.zeros(n, np.int64), js.radius)))
            elif self.alone[v]:
                arms = self.alone[v]
                rows = np.concatenate([poses] * len(arms))
                sides = np.repeat(np.array(arms, np.int64), n)
                sc = view.track_scorer
                out.append((v, (sc.scoring, *sc.bones(rows, sides))))
        return out

    def score(self, poses) -> np.ndarray:
        """The weighted mean eq.(2) (N,) of each pose (both arms) over the views."""
        poses = np.atleast_2d(np.asarray(poses, dtype=np.float64))
        jobs = self._jobs(poses)
        return self._combine(poses, [v for v, _ in jobs], self._bones(jobs))

    def _bones(self, jobs: list) -> list:
        if self.backend is not None:
            return self.backend.bones_of_views([j for _, j in jobs])  # every view in one submit
        return [j[0].bones(*j[1:]) for _, j in jobs]

    def _combine(self, poses, which: list, scores: list) -> np.ndarray:
        n = len(poses)
        total = np.zeros(n)
        for v, sc in zip(which, scores):
            sc = np.asarray(sc, dtype=np.float64)
            if self.shared[v] is not None:
                total += SHARED_WEIGHT * sc
            else:
                total += sc.reshape(len(self.alone[v]), n).sum(axis=0)
        total /= max(self.weight, 1e-12)
        for s, views in enumerate(self.missing):
            for v in views:
                total += HIDDEN_WEIGHT / 2 * self.views[v].visible_fractions(poses, s)
        return total

    def final_scores(self, poses) -> np.ndarray:
        """The last word (N,): as :meth:`score`, but each shared view's term is the rendered union's
        (:meth:`~.joint.JointStage.rendered_scores`: both arms rendered, what one hides of the other left
        out, less the expected face, thinned and graded as the input is), the model the bones stand for."""
        poses = np.atleast_2d(np.asarray(poses, dtype=np.float64))
        jobs = self._jobs(poses, shared=False)
        scores = self._bones(jobs)
        which = [v for v, _ in jobs]
        for v, view in enumerate(self.views):
            if self.shared[v] is not None:
                which.append(v)
                scores.append(view.joint.rendered_scores(poses, self.shared[v]))
        # each shared view's rendered score, kept for the result's per-view scores
        self.last_shared = (poses, {v: sc for v, sc in zip(which, scores) if self.shared[v] is not None})
        return self._combine(poses, which, scores)

    def shared_scores(self, pose) -> dict:
        """{view: eq.(2)} of ``pose``'s rendered union in each shared view, where the last
        :meth:`final_scores` scored it."""
        poses, per_view = getattr(self, "last_shared", (np.zeros((0, 10)), {}))
        rows = np.flatnonzero(np.all(poses == np.asarray(pose, dtype=np.float64), axis=1))
        return {v: float(sc[rows[0]]) for v, sc in per_view.items()} if len(rows) else {}


def improve_views(
    views: list,
    segs: list,
    inputs: list,
    sees,
    pose,
    previous,
    config: MatchConfig,
    limits,
    backend,
    use_prefilter: bool = True,
):
    """The best pose of both arms together over the views, from ``pose`` (the per-arm estimate),
    ``previous`` (or None) and each view's best templates; None where no view's arms share a region.
    ``inputs[v]``: view ``v``'s arm inputs, already set in its scorings (as the matcher's estimate
    leaves them); ``sees`` (V, 2): the views whose input of an arm counts. Returns (pose, score,
    iterations, milliseconds, {shared view: the result's joint eq.(2) there})."""
    t0 = time.perf_counter()
    sees = np.asarray(sees, dtype=bool)
    which = shared_views(views, segs, inputs)
    if not which:
        return None
    shared = [views[v].joint.set_shared(segs[v]) if v in which else None for v in range(len(views))]
    if all(s is None for s in shared):
        return None
    # per arm: the per-arm estimate (the first pair, both arms), the previous frame's, and each view's
    # best templates of it: on the shared region where the view has one, else on the arm's own region, so
    # that a pair can fit both (the shared region's best alone can fit it by leaving an arm's own region
    # in another view: on the front + 45-degree rig's clean scene the right elbow p90 16.0 -> 14.6 degrees)
    per_arm = first_rows(pose, previous)
    jobs = [
        (view, view.joint.scorer.scoring, [0, 1], inputs[v])
        if shared[v] is not None
        else (view, view.scoring, [s for s in (0, 1) if sees[v, s]], inputs[v])
        for v, view in enumerate(views)
    ]
    jobs = [j for j in jobs if j[2]]
    for (_, _, arms, _), rows in zip(jobs, best_templates(jobs, config, backend, use_prefilter)):
        for s, r in zip(arms, rows):
            per_arm[s] += r
    # a view that misses an arm counts against a pose that shows it the arm, as in prefer_hidden (which
    # ran before, on the per-arm estimate: the pairs must not bring back what it left)
    missing = [missing_views(views, inputs, pose, s) for s in (0, 1)]
    scorer = ViewsJointScorer(views, shared, sees, backend, missing)
    out, score, iterations = search_pairs(scorer, pair_up(pose, per_arm), pose, scorer.final_scores, config, limits)
    return out, score, iterations, (time.perf_counter() - t0) * 1e3, scorer.shared_scores(out)
