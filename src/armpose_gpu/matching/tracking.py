"""Tracking: the previous frame's refined pose, scored against this frame as the refinement scores.

An arm whose previous pose still scores at most ``MatchConfig.track_score`` is
not searched; the others are searched, and their best template competes with
the previous pose (on the same scorer) before the refinement starts.

On the GPU with drawn bones (:func:`track_and_search`) the three go into one
submit: the refinement loop from the previous pose (its first pass scores the
previous pose: the tracking score; it refines only when every arm is tracked),
then every view's template search, each arm's candidates skipped on the GPU
when its tracking score passes. Where every arm is tracked, the refinement is
the frame's; an arm that is not has its candidates scored already. Which of the
two the submit holds follows the frame before: where tracking held, the
refinement; where it failed, the search.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..model.pose import ARM
from .multiview import prefilter_jobs
from .scorers import gpu_loops

__all__ = ["score_previous", "rescore_templates", "track_and_search", "Tracked", "track_threshold"]


def track_threshold(config, views_seeing: int) -> float:
    """The score at most which an arm seen in ``views_seeing`` views keeps the previous pose: the
    mean over those views must pass ``track_score / views`` (their sum ``track_score``)."""
    return config.track_score / max(1, int(views_seeing))


def score_previous(scorer, previous: np.ndarray, arms: list) -> dict:
    """eq.(2) of each arm of ``arms`` in the pose ``previous`` (10,), one call: {arm: score}."""
    return dict(zip(list(arms), scorer.score(np.tile(previous, (len(arms), 1)), arms)))


def rescore_templates(scorer, previous: np.ndarray, arms: list, template_poses: list) -> dict:
    """eq.(2) of each arm of ``arms`` with its best template's arm (``template_poses[i]``, a pose
    row) in the pose ``previous``, one call: {arm: score}, on the scorer that scored ``previous``."""
    cand = np.tile(previous, (len(arms), 1))
    for i, s in enumerate(arms):
        cand[i, ARM[s]] = template_poses[i][ARM[s]]
    return dict(zip(arms, scorer.score(cand, arms)))


@dataclass
class Tracked:
    """What :func:`track_and_search` found. ``start`` (2,): each arm's tracking score (the previous
    pose's eq.(2), the mean over the views that see the arm); ``tracked`` (2,): it passed;
    ``jobs``: the search's (view, arms, candidates per arm) and ``scores``: their eq.(2) (the
    tracked arms' not scored; both None where the search was left out); ``refined``: (pose, scores,
    iterations) of the refinement of the previous pose where every arm is tracked and the refinement
    was recorded (the frame's), else the previous pose with 0 iterations; ``refined_views``: its views'
    scores and held visibility (as ``CombinedScorer.refine_on_gpu`` gives them for
    :func:`~armpose_gpu.matching.multiview.loop_view_scores`)."""

    start: np.ndarray
    tracked: np.ndarray
    jobs: list
    scores: list
    refined: tuple
    refined_views: dict = field(default_factory=dict)


def track_and_search(
    views: list, scorers: list, previous: np.ndarray, sees: np.ndarray, arms: list, inputs: list, config, limits,
    *, use_prefilter: bool = True, expect_tracked: bool = True,
) -> Tracked | None:  # fmt: skip
    """Tracking, the template search (its first round: each view's prefilter candidates) and the
    refinement of ``previous`` in one submit (:func:`~armpose_gpu.gpu.refine_loop.run_and_search`).

    ``scorers[v]``: view ``v``'s tracking scorer (drawn bones); ``sees`` (V, 2): the views whose input
    of an arm counts; ``arms``: the arms to track (found ones), searched where tracking fails.
    ``expect_tracked`` (a guess: tracking held, or failed, in the frame before) decides what else the
    submit holds: True, the refinement (the search would be skipped); False, the search (the
    refinement's iterations would do no work), ``refined`` then having 0 iterations. Where the guess
    is wrong, the part left out runs after it (the results are the same either way). ``jobs`` and
    ``scores`` are None where the search was left out.
    Returns None where a scorer cannot refine on the GPU (then tracking, search and refinement go
    one after another)."""
    from ..gpu.refine_loop import run_and_search

    loops = gpu_loops(scorers)
    if loops is None:
        return None
    sees = np.asarray(sees, dtype=bool)
    # the gate as the GPU compares it (f32), so that the host takes the same decision
    gates = np.full(2, -1.0)
    for s in arms:
        gates[s] = float(np.float32(track_threshold(config, sees[:, s].sum())))
    # a tracked frame leaves the search out: it would skip every arm, and its inputs' 16-pixel copies
    # (ScoreKernel.prepare_templates) would be uploaded for nothing
    jobs = None if expect_tracked else prefilter_jobs(views, sees, arms, inputs, config, use_prefilter=use_prefilter)
    searches = [(views[v].scoring.kernel, np.concatenate(cands)) for v, _, cands in jobs or []]
    visibles = [s.start_visibility(previous) for s in scorers]
    radii = [s.radius for s in scorers]
    got = run_and_search(
        loops,
        previous,
        sees,
        visibles,
        config,
        limits,
        radii,
        gates=gates,
        searches=searches,
        refine=expect_tracked,
        tracked=(True, True),  # the refinement starts from the previous pose
    )
    tracked = np.array([s in arms and got.start[s] <= gates[s] for s in (0, 1)])
    scores = None if jobs is None else got.searched
    views = {"views": got.views, "visibles": visibles}
    return Tracked(got.start, tracked, jobs, scores, (got.pose, got.scores, got.iterations), views)
