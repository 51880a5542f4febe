"""The template search (paper 2.5): the prefilter's candidates of each arm, scored by eq.(2) in one call."""

from __future__ import annotations

import numpy as np

from ..backend import Scoring
from ..templates.library import TemplateLibrary
from .config import MatchConfig
from .prefilter import prefilter

__all__ = ["search_templates", "best_of"]


def search_templates(
    library: TemplateLibrary, scoring: Scoring, arms: list, inputs, config: MatchConfig, *, use_prefilter: bool = True
) -> tuple[list, list]:
    """Best (template index, score) per arm of ``arms`` (None for an arm not searched or without
    candidates) and the candidates scored per arm. ``scoring`` holds ``inputs`` already; the
    candidates of all arms are scored in one call (on the GPU one dispatch)."""
    cands = []
    for s in arms:
        c, _ = prefilter(library, s, inputs[s].bbox, config, enabled=use_prefilter)
        cands.append(c)
    best = [None, None]
    counts = [0, 0]
    if not arms:
        return best, counts
    return best_of(arms, cands, scoring.templates(cands, arms))


def best_of(arms: list, cands: list, scores: np.ndarray, keep=None) -> tuple[list, list]:
    """Best (template index, score) per arm and the candidates counted per arm, from the candidates
    ``cands[k]`` of arm ``arms[k]`` and their ``scores`` concatenated; ``keep``: only these arms
    (the others left None and 0)."""
    best: list = [None, None]
    counts = [0, 0]
    start = 0
    for s, c in zip(arms, cands):
        sc = scores[start : start + len(c)]
        start += len(c)
        if keep is not None and s not in keep:
            continue
        if len(c):
            k = int(np.argmin(sc))
            best[s] = (int(c[k]), float(sc[k]))
        counts[s] = len(c)
    return best, counts
