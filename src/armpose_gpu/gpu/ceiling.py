"""Wrappers of the ceiling microkernels: the adapter's arithmetic and memory-bandwidth ceilings."""

from __future__ import annotations

import numpy as np
import wgpu

from .kernel import STORAGE_RO, STORAGE_RW, UNIFORM, GrowBuffer, Kernel, Readback

__all__ = ["FlopsKernel", "CopyKernel", "FLOPS_PARAMS", "COPY_PARAMS"]

FLOPS_PARAMS = np.dtype([("dims", "<u4", 4), ("coef", "<f4", 4)])
COPY_PARAMS = np.dtype([("dims", "<u4", 4)])
_UNIFORM = wgpu.BufferUsage.UNIFORM | wgpu.BufferUsage.COPY_DST
_STORAGE = wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_SRC | wgpu.BufferUsage.COPY_DST


class FlopsKernel(Kernel):
    """f32 FMA throughput; ``run`` returns the per-invocation results (for the reference check)."""

    shader = "ceiling_flops"
    bindings = (UNIFORM, STORAGE_RW)

    def __init__(self, gpu=None) -> None:
        super().__init__(gpu)
        self.params = self.device.create_buffer(size=FLOPS_PARAMS.itemsize, usage=_UNIFORM)
        self.out = GrowBuffer(self.device, _STORAGE, label="flops.out")
        self.readback = Readback(self.device)

    @staticmethod
    def flops(n: int, iterations: int) -> float:
        return float(n) * iterations * 4 * 4 * 2

    def run(self, n: int, iterations: int, a: float = 0.999, b: float = 0.001) -> np.ndarray:
        p = np.zeros((), FLOPS_PARAMS)
        p["dims"][:2] = (n, iterations)
        p["coef"][:2] = (a, b)
        self.device.queue.write_buffer(self.params, 0, p.tobytes())
        self.out.ensure(4 * n)
        enc = self.device.create_command_encoder()
        self._dispatch(enc, self._bind("main", [self.params, self.out]), -(-n // 64))
        return np.frombuffer(self.readback.submit_and_read(enc, self.out, 4 * n), np.float32).copy()


class CopyKernel(Kernel):
    """Storage-buffer copy bandwidth; ``run`` copies and returns the destination."""

    shader = "ceiling_copy"
    bindings = (UNIFORM, STORAGE_RO, STORAGE_RW)

    def __init__(self, gpu=None) -> None:
        super().__init__(gpu)
        self.params = self.device.create_buffer(size=COPY_PARAMS.itemsize, usage=_UNIFORM)
        self.src = GrowBuffer(self.device, _STORAGE, label="copy.src")
        self.dst = GrowBuffer(self.device, _STORAGE, label="copy.dst")
        self.readback = Readback(self.device)

    def upload(self, data: np.ndarray) -> None:
        self.src.write(np.ascontiguousarray(data, np.float32))

    def run(self, n_vec4: int, *, read: bool = True) -> np.ndarray | None:
        groups = -(-n_vec4 // 64)
        gx = min(groups, 65535)
        gy = -(-groups // gx)
        p = np.zeros((), COPY_PARAMS)
        p["dims"][:2] = (n_vec4, gx)
        self.device.queue.write_buffer(self.params, 0, p.tobytes())
        self.dst.ensure(16 * n_vec4)
        enc = self.device.create_command_encoder()
        self._dispatch(enc, self._bind("main", [self.params, self.src, self.dst]), gx, gy)
        nbytes = 16 * n_vec4 if read else 16
        data = self.readback.submit_and_read(enc, self.dst, nbytes)
        return np.frombuffer(data, np.float32).reshape(-1, 4).copy() if read else None
