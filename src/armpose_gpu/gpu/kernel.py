"""The machinery that every kernel wrapper shares.

* :class:`Kernel` owns one compute pipeline with an explicit bind group layout
  (auto layouts silently drop unused bindings). The shader module, the layout
  and the pipelines are made once per device and kept in ``Gpu.pipelines``
  (wgpu does not cache pipelines), so a second wrapper of a kernel reuses them.
* :class:`GrowBuffer` is a long-lived buffer that is only reallocated when a
  bigger size is needed; its ``generation`` tells a wrapper when a bind group
  must be rebuilt.
* :class:`Readback` is a reusable MAP_READ staging buffer. Mapping it is how
  this package waits for the GPU (see :mod:`armpose_gpu.gpu.device`);
  :meth:`Readback.submit_and_read` ends every call that reads a result back.
* :func:`submit` is every submit of the package's work, counted
  (:func:`submits`: what ``armpose-gpu bench`` reports per frame).
"""

from __future__ import annotations

import numpy as np
import wgpu

from .device import Gpu, get_gpu
from .shaders import compile_shader

__all__ = [
    "Kernel",
    "GrowBuffer",
    "Readback",
    "UNIFORM",
    "STORAGE_RO",
    "STORAGE_RW",
    "TEXTURE_U32",
    "TEXTURE_U32_ARRAY",
    "submit",
    "submits",
]

_SUBMITS = 0


def submit(device, command_buffers: list) -> None:
    """``device.queue.submit(command_buffers)``, counted."""
    global _SUBMITS
    _SUBMITS += 1
    device.queue.submit(command_buffers)


def submits() -> int:
    """How many submits this process has made so far through :func:`submit` (differences count a stage's)."""
    return _SUBMITS


UNIFORM = "uniform"
STORAGE_RO = "read-only-storage"
STORAGE_RW = "storage"
TEXTURE_U32 = "texture-uint-2d"  # texture_2d<u32>, read with textureLoad
TEXTURE_U32_ARRAY = "texture-uint-2d-array"  # texture_2d_array<u32>
_TEXTURES = {TEXTURE_U32: wgpu.TextureViewDimension.d2, TEXTURE_U32_ARRAY: wgpu.TextureViewDimension.d2_array}

_BUFFER_TYPES = {
    UNIFORM: wgpu.BufferBindingType.uniform,
    STORAGE_RO: wgpu.BufferBindingType.read_only_storage,
    STORAGE_RW: wgpu.BufferBindingType.storage,
}


class GrowBuffer:
    """A GPU buffer reused across calls and grown (never shrunk) on demand."""

    def __init__(self, device, usage, *, label: str, min_size: int = 256) -> None:
        self.device = device
        self.usage = usage
        self.label = label
        self.buffer = None
        self.size = 0
        self.generation = 0
        self.ensure(min_size)

    def ensure(self, nbytes: int) -> bool:
        """Make room for ``nbytes``; True if a new buffer was made."""
        nbytes = max(16, -(-int(nbytes) // 16) * 16)
        if nbytes <= self.size:
            return False
        size = -(-max(nbytes, self.size + self.size // 2) // 16) * 16  # bindings need multiples of 4
        if self.buffer is not None:
            self.buffer.destroy()
        self.buffer = self.device.create_buffer(label=self.label, size=size, usage=self.usage)
        self.size = size
        self.generation += 1
        return True

    def write(self, data: np.ndarray) -> None:
        data = np.ascontiguousarray(data)
        self.ensure(data.nbytes)
        self.device.queue.write_buffer(self.buffer, 0, data)


class Readback:
    """Copies GPU buffers into one reusable staging buffer and maps it."""

    def __init__(self, device, *, label: str = "readback") -> None:
        self.device = device
        self.staging = GrowBuffer(device, wgpu.BufferUsage.MAP_READ | wgpu.BufferUsage.COPY_DST, label=label)

    def copy(self, encoder, src, nbytes: int, *, src_offset: int = 0, dst_offset: int = 0) -> None:
        """Record a copy of ``nbytes`` of ``src`` into the staging buffer (call :meth:`prepare` first)."""
        encoder.copy_buffer_to_buffer(src, src_offset, self.staging.buffer, dst_offset, -(-nbytes // 4) * 4)

    def prepare(self, nbytes: int) -> None:
        self.staging.ensure(nbytes)

    def submit_and_read(self, encoder, src, nbytes: int) -> bytes:
        """Copy the first ``nbytes`` of ``src`` (a GrowBuffer or GPUBuffer) after the work recorded in
        ``encoder``, submit it and wait for the bytes: the end of every call that reads a result back."""
        self.prepare(nbytes)
        self.copy(encoder, src.buffer if isinstance(src, GrowBuffer) else src, nbytes)
        submit(self.device, [encoder.finish()])
        return self.read(nbytes)

    def read(self, nbytes: int) -> bytes:
        """Wait for the GPU and return the first ``nbytes`` of the staging buffer."""
        n4 = -(-nbytes // 4) * 4
        buf = self.staging.buffer
        buf.map_sync(wgpu.MapMode.READ, 0, n4)
        try:
            data = bytes(buf.read_mapped(0, n4, copy=True))
        finally:
            buf.unmap()
        return data[:nbytes]


def _compiled(gpu: Gpu, shader: str, bindings: tuple, entry_points: tuple, constants: dict | None):
    """(module, bind group layout, pipeline per entry point) of a kernel, made once per device and
    kept in ``gpu.pipelines`` under the shader, its bindings, its entry points and its constants."""
    key = (shader, tuple(bindings), tuple(entry_points), tuple(sorted((constants or {}).items())))
    hit = gpu.pipelines.get(key)
    if hit is not None:
        return hit
    device = gpu.device
    module = compile_shader(device, shader)
    entries = []
    for i, t in enumerate(bindings):
        entry = {"binding": i, "visibility": wgpu.ShaderStage.COMPUTE}
        if t in _TEXTURES:
            entry["texture"] = {
                "sample_type": wgpu.TextureSampleType.uint,
                "view_dimension": _TEXTURES[t],
                "multisampled": False,
            }
        else:
            entry["buffer"] = {"type": _BUFFER_TYPES[t]}
        entries.append(entry)
    layout = device.create_bind_group_layout(label=shader, entries=entries)
    pipeline_layout = device.create_pipeline_layout(bind_group_layouts=[layout])
    pipelines = {}
    for entry in entry_points:
        compute = {"module": module, "entry_point": entry}
        if constants:
            compute["constants"] = constants
        pipelines[entry] = device.create_compute_pipeline(
            label=f"{shader}.{entry}", layout=pipeline_layout, compute=compute
        )
    gpu.pipelines[key] = hit = (module, layout, pipelines)
    return hit


class Kernel:
    """One WGSL compute kernel: a pipeline and its explicit bind group layout.

    Subclasses set ``shader`` (the file name in shaders/ without ``.wgsl``) and
    ``bindings`` (binding types in binding order), and call :meth:`_bind` to
    get (cached) bind groups.
    """

    shader: str = ""
    bindings: tuple[str, ...] = ()
    entry_points: tuple[str, ...] = ("main",)
    timer = None  # a GpuTimer while one is active (armpose_gpu.gpu.timing)

    def __init__(self, gpu: Gpu | None = None, *, constants: dict | None = None) -> None:
        self.gpu = gpu or get_gpu()
        self.device = self.gpu.device
        self.module, self.layout, self.pipelines = _compiled(
            self.gpu, self.shader, self.bindings, self.entry_points, constants
        )
        self.pipeline = self.pipelines[self.entry_points[0]]
        self._bind_cache: dict = {}
        self._max_groups = self.device.limits["max-compute-workgroups-per-dimension"]

    def _bind(self, key, buffers: list) -> object:
        """A bind group for ``buffers`` (GrowBuffer, GPUBuffer or GPUTextureView, or (GrowBuffer or
        GPUBuffer, offset, size) for a range of a buffer), rebuilt only when one changed."""
        stamp = tuple(_stamp(b) for b in buffers)
        hit = self._bind_cache.get(key)
        if hit is not None and hit[0] == stamp:
            return hit[1]
        entries = []
        for i, b in enumerate(buffers):
            if self.bindings[i] in _TEXTURES:
                entries.append({"binding": i, "resource": b})
                continue
            offset, size = 0, None
            if isinstance(b, tuple):
                b, offset, size = b
            buf = b.buffer if isinstance(b, GrowBuffer) else b
            size = buf.size - offset if size is None else size
            entries.append({"binding": i, "resource": {"buffer": buf, "offset": offset, "size": size}})
        group = self.device.create_bind_group(layout=self.layout, entries=entries)
        self._bind_cache[key] = (stamp, group)
        return group

    def _dispatch(self, encoder, group, x: int, y: int = 1, z: int = 1, *, entry: str | None = None, into=None) -> None:
        """Record one dispatch into a compute pass of its own, or into the open pass ``into`` (see
        :func:`open_pass`)."""
        limit = self._max_groups
        if max(x, y, z) > limit:
            raise ValueError(
                f"{self.shader}: dispatch ({x}, {y}, {z}) exceeds the adapter's limit {limit}; use smaller batches"
            )
        pass_ = into if into is not None else self._begin(encoder)
        pass_.set_pipeline(self.pipeline if entry is None else self.pipelines[entry])
        pass_.set_bind_group(0, group)
        pass_.dispatch_workgroups(x, y, z)
        if into is None:
            pass_.end()

    def _begin(self, encoder):
        timer = Kernel.timer
        if timer is not None and timer.device is self.device:
            return encoder.begin_compute_pass(label=self.shader, timestamp_writes=timer.writes(self.shader))
        return encoder.begin_compute_pass(label=self.shader)


def open_pass(encoder, label: str):
    """One compute pass for many dispatches (``Kernel._dispatch(..., into=pass)``; the caller ends it),
    or None while a GpuTimer is active, which times each dispatch in a pass of its own. WebGPU orders
    the dispatches of a pass as it does passes (each dispatch is its own usage scope); on lavapipe a
    pass costs the host about 10 us to record and a dispatch in an open pass a third of that."""
    if Kernel.timer is not None:
        return None
    return encoder.begin_compute_pass(label=label)


def _stamp(b) -> tuple:
    if isinstance(b, tuple):
        return (*_stamp(b[0]), b[1], b[2])
    return (id(b), b.generation) if isinstance(b, GrowBuffer) else (id(b), 0)
