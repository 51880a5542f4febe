"""Wrappers of the section-2.4 kernels: shaders/thin.wgsl (dilate, then thin) and grade.wgsl.

Both work on batches of equally sized windows in the packed bitmask layout
of :mod:`armpose_gpu.gpu.bitmask`; the grade kernel writes u8 values, 4 per u32.
:class:`GradedChain` records dilate+thin -> grade into one command encoder so
that a batch costs one submit and one readback.
"""

from __future__ import annotations

import numpy as np
import wgpu

from ..reference.morphology import grade_value_table
from . import bitmask
from .kernel import STORAGE_RO, STORAGE_RW, UNIFORM, GrowBuffer, Kernel, Readback

__all__ = ["ThinKernel", "GradeKernel", "grade_tiles", "GradedChain", "MAX_WINDOW_WORDS", "THIN_PARAMS", "GRADE_PARAMS"]

MAX_WINDOW_WORDS = 2000  # thin.wgsl's workgroup memory (MAX_WORDS): words * h per window
MAX_RADIUS = 31
GRADE_TILE_H = 32  # grade.wgsl's TILE_H: output rows per workgroup

THIN_PARAMS = np.dtype([("dims", "<u4", 4), ("extra", "<u4", 4)])
GRADE_PARAMS = np.dtype([("dims", "<u4", 4), ("extra", "<u4", 4), ("table", "<u4", (256, 4))])

_STORAGE = wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_DST | wgpu.BufferUsage.COPY_SRC
_UNIFORM = wgpu.BufferUsage.UNIFORM | wgpu.BufferUsage.COPY_DST


def _check_radius(name: str, r: int) -> int:
    r = int(r)
    if not 0 <= r <= MAX_RADIUS:
        raise ValueError(f"{name} must be in 0..{MAX_RADIUS} pixels, got {r}")
    return r


class _WindowKernel(Kernel):
    bindings = (UNIFORM, STORAGE_RO, STORAGE_RW)
    params_dtype: np.dtype

    def __init__(self, gpu=None) -> None:
        super().__init__(gpu)
        self.params = self.device.create_buffer(
            label=f"{self.shader}.params", size=self.params_dtype.itemsize, usage=_UNIFORM
        )

    def _write_params(self, p: np.ndarray) -> None:
        self.device.queue.write_buffer(self.params, 0, p.tobytes())


class ThinKernel(_WindowKernel):
    """Dilation by a disk, then Zhang-Suen thinning to convergence, one workgroup per window.

    References: ``morphology.dilate`` then ``morphology.thin``. ``max_iterations=0``
    returns the dilated mask; ``dilate_radius=0`` thins the input as it is.
    """

    shader = "thin"
    params_dtype = THIN_PARAMS

    def encode(
        self,
        encoder,
        src,
        dst: GrowBuffer,
        *,
        width: int,
        height: int,
        n: int,
        dilate_radius: int,
        max_iterations: int = 256,
    ) -> None:
        words = bitmask.words_for(width)
        if words * height > MAX_WINDOW_WORDS:
            raise ValueError(
                f"thinning window {width}x{height} is too large for one workgroup "
                f"({words * height} words > {MAX_WINDOW_WORDS}); use a lower working resolution"
            )
        dst.ensure(n * height * words * 4)
        p = np.zeros((), self.params_dtype)
        p["dims"] = (words, height, n, max_iterations)
        p["extra"][:2] = (width, _check_radius("dilate radius", dilate_radius))
        self._write_params(p)
        # one bind group per source: the chain thins the silhouette kernel's masks and uploaded ones
        self._dispatch(encoder, self._bind(("main", id(src)), [self.params, src, dst]), 1, 1, n)


def grade_tiles(n: int, width: int, height: int, near=None, reach: int = 0) -> np.ndarray:
    """(T, 4) uint32 (window, word, row block, 0): the grade kernel's tiles (32 pixels x GRADE_TILE_H rows).

    Without ``near``, every tile of the n windows. With it, (K, 3) (window, word, row block) of the
    only bitmask tiles (:mod:`~armpose_gpu.gpu.bitmask`, one word on TILE_ROWS rows) whose input can be
    set, the grade tiles within ``reach`` pixels of one (the dilation and grade radii: the graded value
    is 0 farther from every input pixel).
    """
    words, blocks = bitmask.words_for(width), -(-int(height) // GRADE_TILE_H)
    tw, th = bitmask.WORD_BITS, bitmask.TILE_ROWS
    if near is None:
        win, block, word = np.indices((n, blocks, words)).reshape(3, -1)
    else:
        near = np.asarray(near, dtype=np.int64).reshape(-1, 3)
        need = np.zeros((n, blocks, words), bool)
        win, w, b = near[:, 0], near[:, 1], near[:, 2]
        w0, w1 = np.floor_divide(tw * w - reach, tw), (tw * w + tw - 1 + reach) // tw
        b0 = np.floor_divide(th * b - reach, GRADE_TILE_H)
        b1 = (th * b + th - 1 + reach) // GRADE_TILE_H
        for dw in range(int((w1 - w0).max(initial=0)) + 1):
            for db in range(int((b1 - b0).max(initial=0)) + 1):
                ww, bb = w0 + dw, b0 + db
                ok = (ww <= w1) & (bb <= b1) & (ww >= 0) & (ww < words) & (bb >= 0) & (bb < blocks)
                need[win[ok], bb[ok], ww[ok]] = True
        win, block, word = np.nonzero(need)
    tiles = np.zeros((len(win), 4), np.uint32)
    tiles[:, 0], tiles[:, 1], tiles[:, 2] = win, word, block
    return tiles


class GradeKernel(_WindowKernel):
    """Graded values around a skeleton, u8 (reference: ``morphology.grade``)."""

    shader = "grade"
    bindings = (UNIFORM, STORAGE_RO, STORAGE_RW, STORAGE_RO)
    params_dtype = GRADE_PARAMS
    _last = None

    def __init__(self, gpu=None) -> None:
        super().__init__(gpu)
        self.tiles = GrowBuffer(self.device, _STORAGE, label="grade.tiles")

    def encode(self, encoder, src, dst: GrowBuffer, *, width: int, height: int, n: int, radius: int, tiles=None) -> int:
        """Record the dispatch; returns the output row stride in u32 words.

        ``tiles`` (:func:`grade_tiles`): the tiles to run, the others cleared to 0; default every tile."""
        r = _check_radius("grade radius", radius)
        if r < 1:
            raise ValueError("grade radius must be at least 1 pixel")
        words = bitmask.words_for(width)
        qwords = -(-width // 4)
        nbytes = n * height * qwords * 4
        dst.ensure(nbytes)
        if tiles is None:
            tiles = grade_tiles(n, width, height)
        else:
            encoder.clear_buffer(dst.buffer, 0, nbytes)  # the tiles not run stay 0
        key = (words, height, n, r, width)
        if key != self._last:  # the 4 KiB of parameters change rarely (a frame's windows, a radius)
            p = np.zeros((), self.params_dtype)
            p["dims"] = (words, height, n, r)
            p["extra"][:2] = (width, qwords)
            table = np.zeros(4096, np.uint8)
            values = grade_value_table(r)
            table[: len(values)] = values
            p["table"] = table.view("<u4").reshape(256, 4)
            self._write_params(p)
            self._last = key
        extra = np.array([width, qwords, len(tiles), 0], "<u4")
        self.device.queue.write_buffer(self.params, GRADE_PARAMS.fields["extra"][1], extra.tobytes())
        if len(tiles):
            self.tiles.write(tiles)
            limit = self.device.limits["max-compute-workgroups-per-dimension"]
            x = min(len(tiles), limit)
            group = self._bind("main", [self.params, src, dst, self.tiles])
            self._dispatch(encoder, group, x, -(-len(tiles) // x), 1)
        return qwords


class GradedChain:
    """dilate+thin -> grade over a batch of bitmask windows, one submit.

    ``run`` takes bool masks (n, h, w) and returns the graded u8 images (n, h, w);
    ``encode`` chains after a kernel that left bitmasks in a GPU buffer (the
    silhouette kernel's ``mask`` entry point, or uploaded input masks).
    """

    def __init__(self, gpu=None) -> None:
        self.thin = ThinKernel(gpu)
        self.gpu = self.thin.gpu
        self.device = self.thin.device
        self.grade = GradeKernel(self.gpu)
        self.masks = GrowBuffer(self.device, _STORAGE, label="chain.masks")
        self.skeleton = GrowBuffer(self.device, _STORAGE, label="chain.skeleton")
        self.graded = GrowBuffer(self.device, _STORAGE, label="chain.graded")
        self.readback = Readback(self.device, label="chain.readback")
        self.run(np.zeros((1, 8, 8), bool), dilate_radius=1, grade_radius=1)  # warm-up: compile all three

    def encode(
        self,
        encoder,
        src,
        *,
        width: int,
        height: int,
        n: int,
        dilate_radius: int,
        grade_radius: int,
        stop_after: str = "grade",
        near=None,
    ):
        """Record the chain on bitmasks in ``src``; returns (buffer, nbytes, row stride in u32).

        ``near`` (K, 3) (window, word, row block): the only bitmask tiles of ``src`` that can
        hold set pixels, when the caller knows them (the silhouette kernel's tiles); the grade
        kernel then runs only near them."""
        words = bitmask.words_for(width)
        if stop_after == "dilate":
            self.thin.encode(
                encoder,
                src,
                self.skeleton,
                width=width,
                height=height,
                n=n,
                dilate_radius=dilate_radius,
                max_iterations=0,
            )
            return self.skeleton, n * height * words * 4, words
        self.thin.encode(encoder, src, self.skeleton, width=width, height=height, n=n, dilate_radius=dilate_radius)
        if stop_after == "thin":
            return self.skeleton, n * height * words * 4, words
        tiles = None if near is None else grade_tiles(n, width, height, near, dilate_radius + grade_radius + 1)
        qwords = self.grade.encode(
            encoder, self.skeleton, self.graded, width=width, height=height, n=n, radius=grade_radius, tiles=tiles
        )
        return self.graded, n * height * qwords * 4, qwords

    def run(
        self, masks: np.ndarray, *, dilate_radius: int, grade_radius: int, stop_after: str = "grade", near=None
    ) -> np.ndarray:
        """Masks (n, h, w) -> graded u8 (n, h, w) (or bool after ``dilate`` / ``thin``); ``near`` as in
        :meth:`encode` (the bitmask tiles that hold every set pixel of the masks)."""
        m = np.asarray(masks).astype(bool)
        if m.ndim == 2:
            m = m[None]
        if m.ndim != 3 or 0 in m.shape:
            raise ValueError(f"masks must have shape (n, h, w) with no empty axis, got {m.shape}")
        n, h, w = m.shape
        self.masks.write(bitmask.pack(m))
        encoder = self.device.create_command_encoder()
        buf, nbytes, stride = self.encode(
            encoder,
            self.masks,
            width=w,
            height=h,
            n=n,
            dilate_radius=dilate_radius,
            grade_radius=grade_radius,
            stop_after=stop_after,
            near=near,
        )
        data = self.readback.submit_and_read(encoder, buf, nbytes)
        if stop_after == "grade":
            return np.frombuffer(data, np.uint8).reshape(n, h, stride * 4)[:, :, :w].copy()
        return bitmask.unpack(np.frombuffer(data, np.uint32).reshape(n, h, stride), w)
