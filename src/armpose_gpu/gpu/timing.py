"""GPU time per kernel from timestamp queries (where the adapter has them), beside the wall clock.

with GpuTimer(gpu) as timer:
    kernel_call()              # every compute pass records its start and end
timer.milliseconds()           # {shader name: GPU milliseconds, summed over its passes}
"""

from __future__ import annotations

import numpy as np
import wgpu

from .kernel import Kernel

__all__ = ["GpuTimer"]


class GpuTimer:
    def __init__(self, gpu, capacity: int = 256) -> None:
        if not gpu.has_timestamps:
            raise RuntimeError("this adapter has no timestamp queries")
        self.device = gpu.device
        self.capacity = capacity
        self.queries = self.device.create_query_set(type=wgpu.QueryType.timestamp, count=2 * capacity)
        self.resolve = self.device.create_buffer(
            size=16 * capacity, usage=wgpu.BufferUsage.QUERY_RESOLVE | wgpu.BufferUsage.COPY_SRC
        )
        self.labels: list[str] = []

    def writes(self, label: str) -> dict:
        if len(self.labels) >= self.capacity:
            raise RuntimeError(f"GpuTimer holds {self.capacity} passes; make a larger one")
        i = len(self.labels)
        self.labels.append(label)
        return {"query_set": self.queries, "beginning_of_pass_write_index": 2 * i, "end_of_pass_write_index": 2 * i + 1}

    def __enter__(self) -> GpuTimer:
        self.labels.clear()
        Kernel.timer = self
        return self

    def __exit__(self, *exc) -> None:
        Kernel.timer = None

    def milliseconds(self) -> dict:
        """GPU milliseconds per shader, summed over the passes recorded."""
        n = len(self.labels)
        if n == 0:
            return {}
        enc = self.device.create_command_encoder()
        enc.resolve_query_set(self.queries, 0, 2 * n, self.resolve, 0)
        self.device.queue.submit([enc.finish()])
        ticks = np.frombuffer(self.device.queue.read_buffer(self.resolve, 0, 16 * n), np.uint64).reshape(n, 2)
        out: dict = {}
        for label, (a, b) in zip(self.labels, ticks):
            out[label] = out.get(label, 0.0) + max(int(b) - int(a), 0) / 1e6  # WebGPU timestamps are nanoseconds
        return out
