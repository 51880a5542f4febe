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

__all__ = ["ThinKernel", "GradeKernel", "GradedChain", "MAX_WINDOW_WORDS", "THIN_PARAMS", "GRADE_PARAMS"]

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


class GradeKernel(_WindowKernel):
    """Graded values around a skeleton, u8 (reference: ``morphology.grade``)."""

    shader = "grade"
    params_dtype = GRADE_PARAMS
    _last = None

    def encode(self, encoder, src, dst: GrowBuffer, *, width: int, height: int, n: int, radius: int) -> int:
        """Record the dispatch; returns the output row stride in u32 words."""
        r = _check_radius("grade radius", radius)
        if r < 1:
            raise ValueError("grade radius must be at least 1 pixel")
        words = bitmask.words_for(width)
        qwords = -(-width // 4)
        dst.ensure(n * height * qwords * 4)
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
        self._dispatch(encoder, self._bind("main", [self.params, src, dst]), words, -(-height // GRADE_TILE_H), n)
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
    ):
        """Record the chain on bitmasks in ``src``; returns (buffer, nbytes, row stride in u32)."""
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
        qwords = self.grade.encode(
            encoder, self.skeleton, self.graded, width=width, height=height, n=n, radius=grade_radius
        )
        return self.graded, n * height * qwords * 4, qwords

    def run(self, masks: np.ndarray, *, dilate_radius: int, grade_radius: int, stop_after: str = "grade") -> np.ndarray:
        """Masks (n, h, w) -> graded u8 (n, h, w) (or bool after ``dilate`` / ``thin``)."""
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
        )
        data = self.readback.submit_and_read(encoder, buf, nbytes)
        if stop_after == "grade":
            return np.frombuffer(data, np.uint8).reshape(n, h, stride * 4)[:, :, :w].copy()
        return bitmask.unpack(np.frombuffer(data, np.uint32).reshape(n, h, stride), w)
