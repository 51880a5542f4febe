"""The packed bitmask layout shared by the morphology kernels and their references.

A window of ``w x h`` pixels is ``h`` rows of ``ceil(w / 32)`` uint32 words;
pixel ``x`` of a row is bit ``x % 32`` of word ``x // 32`` (little-endian bit
order), and the bits past ``w`` are 0.

A tile is one word on ``TILE_ROWS`` rows (32 x 8 pixels): the silhouette mask runs
and lists its work by tiles, and tells the graded chain's grade step by them where
its output can be set.
"""

from __future__ import annotations

import numpy as np

__all__ = ["pack", "unpack", "words_for", "WORD_BITS", "TILE_ROWS"]

WORD_BITS = 32  # pixels per word
TILE_ROWS = 8  # rows per tile


def words_for(width: int) -> int:
    return -(-int(width) // WORD_BITS)


def pack(mask: np.ndarray) -> np.ndarray:
    """Bool/0-1 masks ``(..., h, w)`` to words ``(..., h, ceil(w/32))`` uint32."""
    m = np.asarray(mask).astype(bool)
    w = m.shape[-1]
    pad = words_for(w) * 32 - w
    if pad:
        m = np.concatenate([m, np.zeros(m.shape[:-1] + (pad,), dtype=bool)], axis=-1)
    return np.ascontiguousarray(np.packbits(m, axis=-1, bitorder="little")).view("<u4")


def unpack(words: np.ndarray, width: int) -> np.ndarray:
    """Words ``(..., h, n)`` uint32 back to bool masks ``(..., h, width)``."""
    w = np.ascontiguousarray(words, dtype=np.uint32)
    bits = np.unpackbits(w.view(np.uint8), axis=-1, bitorder="little")
    return bits[..., :width].astype(bool)
