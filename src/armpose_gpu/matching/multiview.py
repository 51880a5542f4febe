"""Several calibrated views of one subject: eq.(2) over the views that see an arm.

A pose's score for an arm is the mean of its eq.(2) in the views whose
segmentation found that arm; a view where the arm is missing, merged beyond
use or out of frame adds nothing for it. The mean ranks poses exactly as the
sum does (the views that see an arm are the same for every pose of one
frame), and it keeps the score in eq.(2)'s range [0, 1], so the reported
scores mean the same with one view or several. Tracking keeps the previous
pose only when the sum over the views passes ``MatchConfig.track_score``
(the mean passes ``track_score / views``): measured on 75 frames of a front
and a 45-degree view, the mean against the one-view threshold tracked 76 of
150 arms at an elbow error of 3.9 degrees median (wrist 2.3 cm), the sum 47
of 150 at 3.4 degrees (1.8 cm).

The template search joins the views by pose index (the pose set is shared):
each view's prefilter proposes poses and scores them, and the best of every
view are scored in the other views that see the arm, so the chosen pose fits
all of them.
"""

from __future__ import annotations

import numpy as np

from ..model.pose import ARM, ELBOW
from .config import MatchConfig
from .prefilter import prefilter
from .scorers import gpu_loops

__all__ = [
    "CombinedScorer",
    "search_views",
    "prefilter_jobs",
    "refine_from_starts",
    "view_scores",
    "loop_view_scores",
    "prefer_hidden",
    "missing_views",
    "DISAGREE",
    "RUNNERS_UP",
]

# a refined arm whose eq.(2) in some view is above this is refined again, alone, from each view's
# own best template (good fits score 0.02-0.15 per view, the failures 0.2-0.6). Measured on 90
# two-view frames (elbow error median / p90): no second start 5.3 / 14.3 degrees; 0.2: 5.0 / 14.4;
# 0.1: 4.6 / 13.6, at 1.2x the frame time of no second start; every arm: 4.7 / 13.7, at 2.5x
DISAGREE = 0.1
# ... and from the search's RUNNERS_UP next best poses by the mean over the views. A template's eq.(2)
# is a poor guide to where its refinement ends: on the front+45 pair's worst frames the truth scored
# half the estimate's eq.(2) in both views, and the start that refined into it ranked 2nd-12th.
# Measured (tools/bench_accuracy.py --rig front+45, tracking, elbow-angle p90 left / right, 192
# frames): none 10.4 / 15.2 (clean), 8.9 / 17.4 (mesh); 3: 8.5 / 14.4, 8.2 / 12.8; runners-up for
# every searched arm, not only where a view disagrees: about the same, at 0.65x the frame rate of
# `armpose-gpu bench --views 2` (where a view disagrees: the median frame unchanged)
RUNNERS_UP = 3


class CombinedScorer:
    """The scorer interface (``score(poses, sides)``) over several views' scorers.

    ``sees[v][s]``: view ``v`` found arm ``s`` (its input is usable). Each view
    scores, in one call, the rows of the arms it sees; a row no view sees scores 1.
    """

    def __init__(self, scorers: list, sees: list, backend=None) -> None:
        self.scorers = scorers
        self.sees = np.asarray(sees, dtype=bool)  # (V, 2)
        # drawn bones of every view in one submit (the backend's bones_of_views), else one call per view
        self.backend = backend if backend is not None and all(hasattr(s, "bones") for s in scorers) else None

    def score(self, poses, sides) -> np.ndarray:
        poses = np.asarray(poses, dtype=np.float64)
        sides = np.broadcast_to(np.asarray(sides, dtype=np.int64), (len(poses),))
        total = np.zeros(len(poses))
        count = np.zeros(len(poses))
        rows = [np.flatnonzero(sees[sides]) for sees in self.sees]
        if self.backend is not None:
            busy = [v for v, r in enumerate(rows) if len(r)]
            jobs = [(self.scorers[v].scoring, *self.scorers[v].bones(poses[rows[v]], sides[rows[v]])) for v in busy]
            scores = [None] * len(rows)
            for v, sc in zip(busy, self.backend.bones_of_views(jobs)):
                scores[v] = sc
        else:
            scores = [s.score(poses[r], sides[r]) if len(r) else None for s, r in zip(self.scorers, rows)]
        for r, sc in zip(rows, scores):
            if len(r):
                total[r] += sc
                count[r] += 1
        return np.where(count > 0, total / np.maximum(count, 1), 1.0)

    def hold_visibility(self, pose) -> None:
        """Bones: what hides each arm, found once per view (see BoneScorer.hold_visibility)."""
        for scorer in self.scorers:
            scorer.hold_visibility(pose)

    def refine_on_gpu(self, pose, found, config, limits, tracked=(False, False), out: dict | None = None):
        """Bones of every view on the GPU: the whole refinement in one submit
        (:func:`~armpose_gpu.gpu.refine_loop.run_views`, each step's score the mean over the views
        that see the arm, as :meth:`score`); None where a view's scorer cannot (then the host refines).
        ``out``: a dict that gets ``views`` (V, 2), each view's eq.(2) of the refined arms (None with
        more views than the loop keeps), and ``visibles``, each view's visibility the loop held (the
        start's), for :func:`loop_view_scores`."""
        from ..gpu.refine_loop import run_and_search

        loops = gpu_loops(self.scorers)
        if loops is None:
            return None
        visibles = [s.start_visibility(pose) for s in self.scorers]
        radii = [s.radius for s in self.scorers]
        got = run_and_search(loops, pose, self.sees, visibles, config, limits, radii, tracked=tracked)
        if out is not None:
            out.update(views=got.views, visibles=visibles)
        return got.pose, got.scores, got.iterations

    def refine_starts_on_gpu(self, poses, config, limits) -> list | None:
        """:meth:`refine_on_gpu` of each of ``poses`` (P, 10) from scratch, side by side in one submit
        (:func:`~armpose_gpu.gpu.refine_loop.run_starts`: each the steps of its run alone); a list of
        (pose, scores, iterations) per start, or None where a view's scorer cannot (then the host refines)."""
        from ..gpu.refine_loop import run_starts

        loops = gpu_loops(self.scorers)
        if loops is None:
            return None
        poses = np.atleast_2d(np.asarray(poses, dtype=np.float64))
        visibles = [s.start_visibilities(poses) for s in self.scorers]
        radii = [s.radius for s in self.scorers]
        runs = run_starts(loops, poses, self.sees, visibles, config, limits, radii)
        return [(r.pose, r.scores, r.iterations) for r in runs]


def search_views(
    views: list,
    sees: np.ndarray,
    arms: list,
    inputs: list,
    config: MatchConfig,
    *,
    use_prefilter=True,
    shortlist=32,
    backend=None,
    first=None,
):
    """Best (pose index, score) per arm of ``arms`` over all views, the poses scored per arm, and
    per arm the pose indices :func:`refine_from_starts` may start again from: each view's own best
    and the RUNNERS_UP next best by the mean over the views.

    ``inputs[v]`` are view ``v``'s arm inputs, already set in its scoring. Each
    view first scores its own prefilter's candidates (one call per view for
    both arms); the ``shortlist`` best poses of every view are then scored in
    the other views that see the arm (one more call per view), and the mean
    over the views decides among them. Scoring every view's candidates in
    every view costs about 10 us per template and view on lavapipe, most of it
    on poses no view ranks near the top.

    ``first``: the first round already scored, (jobs, scores) of
    :func:`~armpose_gpu.matching.tracking.track_and_search` (its arms a superset of ``arms``).
    """
    best: list = [None, None]
    counts = [0, 0]
    if not arms:
        return best, counts, [[], []]
    scored = [dict() for _ in views]  # per view: {arm: {pose index: eq.(2)}}
    if first is None:
        jobs = prefilter_jobs(views, sees, arms, inputs, config, use_prefilter=use_prefilter)
        first = (jobs, _templates_of_views(views, jobs, backend))
    for (v, seen, cands), scores in zip(*first):
        start = 0
        for s, c in zip(seen, cands):
            if s in arms:  # (the first round may hold arms tracking kept since: skipped, not scored)
                pose_index = views[v].library.pose_index[c].tolist()
                scored[v][s] = dict(zip(pose_index, scores[start : start + len(c)].tolist()))
            start += len(c)
    short = {}
    for s in arms:
        keep = set()
        for v in range(len(views)):
            own = scored[v].get(s, {})
            keep.update(sorted(own, key=own.get)[:shortlist])
        short[s] = np.array(sorted(keep), dtype=np.int64)
        counts[s] = sum(len(scored[v].get(s, {})) for v in range(len(views)))
    jobs, rest = [], []
    for v, view in enumerate(views):
        missing = {s: [k for k in short[s].tolist() if k not in scored[v].get(s, {})] for s in arms if sees[v, s]}
        missing = {s: k for s, k in missing.items() if k}
        if not missing:
            continue
        seen = list(missing)
        templates = [view.library.template_index(s)[np.array(missing[s])] for s in seen]
        has = [t >= 0 for t in templates]
        jobs.append((v, seen, [t[h] for t, h in zip(templates, has)]))
        rest.append((missing, templates, has))
    for (v, seen, _), (missing, templates, has), scores in zip(jobs, rest, _templates_of_views(views, jobs, backend)):
        start = 0
        for s, t, h in zip(seen, templates, has):
            sc = np.ones(len(t))  # a pose without a template in this view: the arm is not in its image
            sc[h] = scores[start : start + int(h.sum())]
            start += int(h.sum())
            scored[v].setdefault(s, {}).update(zip(missing[s], sc.tolist()))
    starts: list = [[], []]
    own = _own_best(scored, arms)
    for s in arms:
        if not len(short[s]):
            continue
        views_seeing = [v for v in range(len(views)) if sees[v, s]]
        mean = np.mean([[scored[v][s][k] for k in short[s].tolist()] for v in views_seeing], axis=0)
        order = np.argsort(mean, kind="stable")
        best[s] = (int(short[s][order[0]]), float(mean[order[0]]))
        others = {row[s] for row in own if row[s] is not None} | set(short[s][order[1 : 1 + RUNNERS_UP]].tolist())
        starts[s] = sorted(others - {best[s][0]})
    return best, counts, starts


def prefilter_jobs(views: list, sees: np.ndarray, arms: list, inputs: list, config, *, use_prefilter=True) -> list:
    """The search's first round: per view that sees some arm of ``arms``, (view, the arms it sees,
    each arm's prefilter candidates in that view's library)."""
    jobs = []
    for v, view in enumerate(views):
        seen = [s for s in arms if sees[v, s]]
        if seen:
            cands = [prefilter(view.library, s, inputs[v][s].bbox, config, enabled=use_prefilter)[0] for s in seen]
            jobs.append((v, seen, cands))
    return jobs


def _templates_of_views(views: list, jobs: list, backend) -> list:
    """eq.(2) of each job's (view, arms, candidates per arm) templates against that view's inputs: every
    view in one submit with ``backend`` (:meth:`~armpose_gpu.backend.Backend.templates_of_views`), else
    one call per view."""
    if backend is not None:
        return backend.templates_of_views([(views[v].scoring, cands, seen) for v, seen, cands in jobs])
    return [views[v].scoring.templates(cands, seen) for v, seen, cands in jobs]


def _own_best(scored: list, arms: list) -> list:
    """Per view and arm the pose index that view alone ranks first among its own candidates."""
    out = []
    for view_scores in scored:
        row: list = [None, None]
        for s in arms:
            own = view_scores.get(s)
            if own:
                row[s] = min(own, key=own.get)
        out.append(row)
    return out


def view_scores(views: list, pose: np.ndarray, inputs: list, sees=None, backend=None, known=None) -> list:
    """eq.(2) of ``pose`` in each view, per arm (None where the view does not see the arm), on the
    scorer each view tracks with (drawn bones when it refines with them).

    The last answer is kept on the first view: the refinement asks for the refined pose's scores
    (DISAGREE) and the matcher again for its result, the same question of the same frame where no
    second start moved the pose. The key holds the views, the pose, the arms each view sees and the
    inputs' identities (the inputs are kept with it, so that their ids stay theirs). ``known``: the answer
    already measured (:func:`loop_view_scores`), kept as this one's."""
    arms_of = [
        tuple(s for s in (0, 1) if (inp[s].usable if sees is None else sees[v, s])) for v, inp in enumerate(inputs)
    ]
    key = (tuple(map(id, views)), np.asarray(pose, dtype=np.float64).tobytes(), tuple(arms_of), tuple(map(id, inputs)))
    last = getattr(views[0], "_last_view_scores", None)
    if last is not None and last[0] == key:
        return [list(row) for row in last[2]]
    if known is not None:
        views[0]._last_view_scores = (key, inputs, [list(row) for row in known])
        return [list(row) for row in known]
    out = [[None, None] for _ in views]
    busy = [v for v, arms in enumerate(arms_of) if arms]
    scorers = [views[v].track_scorer for v in busy]
    rows = [(np.tile(pose, (len(arms_of[v]), 1)), list(arms_of[v])) for v in busy]
    if backend is not None and all(hasattr(sc, "bones") for sc in scorers):
        # drawn bones of every view in one submit
        scores = backend.bones_of_views([(sc.scoring, *sc.bones(p, a)) for sc, (p, a) in zip(scorers, rows)])
    else:
        scores = [sc.score(p, a) for sc, (p, a) in zip(scorers, rows)]
    for v, sc in zip(busy, scores):
        for s, x in zip(arms_of[v], sc):
            out[v][s] = float(x)
    views[0]._last_view_scores = (key, inputs, [list(row) for row in out])
    return out


def loop_view_scores(views: list, sees, pose, out: dict) -> list | None:
    """Each view's eq.(2) of ``pose`` per arm (as :func:`view_scores` gives it: None where the view does not
    see the arm), taken from the GPU refinement that ended at ``pose`` (``out``, filled by
    :meth:`CombinedScorer.refine_on_gpu`) where that is what :func:`view_scores` would measure: where every
    view's visibility of ``pose`` is the one the loop held (the start's). None where it is not, or where the
    loop kept no view scores (the host's refinement; more views than it keeps)."""
    measured = out.get("views")
    if measured is None or np.shape(measured)[0] != len(views):
        return None
    for view, held in zip(views, out["visibles"]):
        fresh = view.track_scorer.start_visibility(pose)
        if (fresh is None) != (held is None) or (fresh is not None and not np.array_equal(fresh, held, equal_nan=True)):
            return None
    sees = np.asarray(sees, dtype=bool)
    return [[float(measured[v, s]) if sees[v, s] else None for s in (0, 1)] for v in range(len(views))]


def refine_from_starts(
    views, sees, pose, scores, inputs, config, backend, starts, source, refined=None, refined_views=None
):
    """Refinement over the views, from the search's pose and, for an arm the search chose
    (``source[s] == "template"``) that some view disagrees with, also from the search's other
    starts of the arm (``starts[s]``, pose indices: each view's own best template and the runners-up
    of :func:`search_views`): the views' silhouettes can favour different depth branches, and a
    start that fits one view badly can hold the refinement in the wrong one. The best final score
    per arm is kept (see DISAGREE, RUNNERS_UP). ``refined``: the refinement of ``pose`` already run
    (pose, scores, iterations), ``refined_views`` its GPU loop's view scores (Tracked.refined_views).
    An arm whose source is "tracking" is refined from the previous frame's pose, with the finer
    first steps (MatchConfig.first_steps). Returns (pose, scores, iterations)."""
    from .refinement import refine_views, refine_views_from

    found = np.asarray(sees).any(axis=0)
    library_poses = views[0].library.poses
    if refined is None:
        tracked = [src == "tracking" for src in source]
        out = {}
        refined = refine_views(views, sees, pose, scores, inputs, config, backend, tracked, out=out)
    else:
        out = refined_views or {}
    # each view's eq.(2) of the refined pose as the loop measured it, where that is what view_scores measures
    known = loop_view_scores(views, sees, refined[0], out)
    pose, scores, iterations = (np.array(x) for x in refined)
    per_view = view_scores(views, pose, inputs, sees, backend, known=known)
    for s in (0, 1):
        if not (found[s] and source[s] == "template"):
            continue
        if not any(row[s] is not None and row[s] > DISAGREE for row in per_view):
            continue
        if not len(starts[s]):
            continue
        only = sees & (np.arange(2) == s)  # refine this arm alone, from each start (the other arm's as it is)
        alts = np.repeat(pose[None], len(starts[s]), axis=0)
        alts[:, ARM[s]] = library_poses[np.asarray(starts[s], dtype=int)][:, ARM[s]]
        for alt_pose, alt_scores, alt_iterations in refine_views_from(views, only, alts, inputs, config, backend):
            iterations[s] += alt_iterations[s]
            if alt_scores[s] < scores[s]:
                pose[ARM[s]] = alt_pose[ARM[s]]
                scores[s] = alt_scores[s]
    return pose, scores, iterations


# the hidden-view check (prefer_hidden): a view where an arm is missing counts against a pose that shows
# the arm there by HIDDEN_WEIGHT x the fraction of its bone that view would see unhidden; checked where
# the estimate shows at least HIDDEN_LEAST of it
HIDDEN_WEIGHT = 0.5
HIDDEN_LEAST = 0.25


def prefer_hidden(views, sees, pose, scores, inputs, config, backend):
    """An arm that some view sees and another view misses (its segmentation found no region, with the
    arm's joints inside that image): where the estimate would show that view at least HIDDEN_LEAST of
    the arm's bone unhidden, the views that see the arm cannot have told its depth (one silhouette,
    the depth branches of :mod:`armpose_gpu.matching.branches`), and the miss can. The arm's other
    depth branches in each seeing view's camera are scored with the penalty HIDDEN_WEIGHT x the bone
    fraction the missing views would see; the best is refined over the seeing views and replaces the
    estimate where its score plus its penalty is lower. Returns (pose, scores, extra iterations)."""
    from .branches import depth_branches
    from .refinement import refine_views

    sees = np.asarray(sees, dtype=bool)
    pose, scores = np.array(pose, dtype=np.float64), np.array(scores, dtype=np.float64)
    extra = np.zeros(2, dtype=int)
    limits = views[0].refiner.limits
    for s in (0, 1):
        if not sees[:, s].any():
            continue
        missing = missing_views(views, inputs, pose, s)
        if not missing:
            continue

        def penalty(p, s=s, missing=missing):
            return HIDDEN_WEIGHT * sum(float(views[v].visible_fraction(p)[s]) for v in missing)

        now = penalty(pose)
        if now < HIDDEN_WEIGHT * HIDDEN_LEAST:
            continue
        starts = [
            row
            for v in np.flatnonzero(sees[:, s])
            for row in depth_branches(views[v].body, views[v].work_camera, pose, s)[1:]
            if limits.elbow_min <= row[ELBOW[s]] <= limits.elbow_max
        ]
        if not starts:
            continue
        starts = np.array(starts)
        scorer = CombinedScorer([v.track_scorer for v in views], sees & (np.arange(2) == s), backend)
        raw = scorer.score(starts, np.full(len(starts), s)) + [penalty(p) for p in starts]
        k = int(np.argmin(raw))
        if raw[k] >= scores[s] + now:
            continue
        only = sees & (np.arange(2) == s)
        alt_pose, alt_scores, alt_iterations = refine_views(views, only, starts[k], np.ones(2), inputs, config, backend)
        extra[s] += int(alt_iterations[s])
        if alt_scores[s] + penalty(alt_pose) < scores[s] + now:
            pose[ARM[s]] = alt_pose[ARM[s]]
            scores[s] = alt_scores[s]
    return pose, scores, extra


def missing_views(views: list, inputs: list, pose, s: int) -> list:
    """The views that found no region of arm ``s`` (``inputs[v][s]`` MISSING) where ``pose`` puts its elbow
    and wrist inside their image: a miss that can count against a pose showing them the arm."""
    from ..segmentation.config import Status

    return [v for v, inp in enumerate(inputs) if inp[s].status == Status.MISSING and _in_image(views[v], pose, s)]


def _in_image(view, pose, s) -> bool:
    """Arm ``s``'s elbow and wrist of ``pose`` project inside ``view``'s working image."""
    from ..model.pose import forward_kinematics

    p = view.work_camera.project(forward_kinematics(view.body, pose)[0])[s, 1:3]
    w, h = view.work_camera.image_size
    return bool(np.all((p >= 0) & (p < (w, h))))
