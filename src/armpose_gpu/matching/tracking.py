"""Tracking: the previous frame's refined pose, scored against this frame as the refinement scores.

An arm whose previous pose still scores at most ``MatchConfig.track_score`` is
not searched; the others are searched, and their best template competes with
the previous pose (on the same scorer) before the refinement starts.
"""

from __future__ import annotations

import numpy as np

from ..model.pose import ARM

__all__ = ["score_previous", "rescore_templates"]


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
