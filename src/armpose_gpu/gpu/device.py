"""The one place that finds a wgpu adapter and makes the device.

``ARMPOSE_GPU_ADAPTER`` may name the adapter: a case-insensitive substring of
its device, vendor or description (``llvmpipe`` picks lavapipe, Mesa's
software Vulkan, when a real GPU is present too). Without it the
high-performance adapter that wgpu offers is used.

Waiting for the GPU: wgpu-py 0.32.0's ``queue.on_submitted_work_done_sync()``
raises TypeError, so this package never calls it. Every wait maps a staging
buffer (``GPUBuffer.map_sync``), which blocks until the submitted work that
wrote it has finished; see :class:`armpose_gpu.gpu.kernel.Readback`.
"""

from __future__ import annotations

import os
import sys
import tempfile
from dataclasses import dataclass, field
from functools import lru_cache

__all__ = ["GPUUnavailableError", "Gpu", "get_gpu", "adapter_info", "INSTALL_HINT"]

ADAPTER_ENV = "ARMPOSE_GPU_ADAPTER"

INSTALL_HINT = (
    "armpose-gpu needs a Vulkan (or Metal/D3D12) adapter for its compute shaders. "
    "On a machine without a GPU install Mesa's software Vulkan driver, lavapipe: "
    "`sudo apt-get install mesa-vulkan-drivers` (Debian/Ubuntu), then run again. "
    "To check what wgpu sees: `armpose-gpu info`. Or use backend='numpy' (slow, no GPU needed)."
)


class GPUUnavailableError(RuntimeError):
    """No usable wgpu adapter; the message says how to install lavapipe."""


@dataclass(frozen=True)
class Gpu:
    """The adapter and device that every kernel of this process shares.

    ``pipelines``: the compiled kernels of this device (shader module, bind group
    layout, pipelines), filled by :class:`armpose_gpu.gpu.kernel.Kernel` once per kernel.
    """

    adapter: object
    device: object
    pipelines: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def info(self) -> dict:
        return adapter_info(self.adapter)

    @property
    def has_timestamps(self) -> bool:
        return "timestamp-query" in self.device.features

    @property
    def is_software(self) -> bool:
        name = (self.info.get("device", "") + " " + self.info.get("vendor", "")).lower()
        return "llvmpipe" in name or "lavapipe" in name or self.info.get("adapter_type", "").upper() == "CPU"


def adapter_info(adapter) -> dict:
    """The adapter's info as a plain dict (device, vendor, backend, driver...)."""
    info = adapter.info
    return {k: info[k] for k in info} if hasattr(info, "keys") else dict(info)


def _quiet_runtime_dir() -> None:
    # Mesa's Vulkan WSI complains on stderr when XDG_RUNTIME_DIR is unset, which
    # is the norm on headless machines; we never use a window, so give it a
    # private empty directory.
    if not os.environ.get("XDG_RUNTIME_DIR"):
        import atexit
        import shutil

        path = tempfile.mkdtemp(prefix="armpose-gpu-xdg-")
        os.environ["XDG_RUNTIME_DIR"] = path
        atexit.register(shutil.rmtree, path, ignore_errors=True)  # one per process: removed at its exit


@lru_cache(maxsize=1)
def get_gpu() -> Gpu:
    """The process-wide adapter and device, made on first use.

    Raises :class:`GPUUnavailableError` with installation advice when wgpu
    finds no adapter (or none matching ``ARMPOSE_GPU_ADAPTER``).
    """
    _quiet_runtime_dir()
    try:
        import wgpu
    except ImportError as exc:  # pragma: no cover - wgpu is a hard dependency
        raise GPUUnavailableError(f"the wgpu package cannot be imported ({exc}); reinstall armpose-gpu") from None

    wanted = os.environ.get(ADAPTER_ENV, "").strip().lower()
    try:
        if wanted:
            adapters = wgpu.gpu.enumerate_adapters_sync()
            names = []
            adapter = None
            for a in adapters:
                info = adapter_info(a)
                text = " ".join(str(info.get(k, "")) for k in ("device", "vendor", "description")).lower()
                names.append(info.get("device", "?"))
                if wanted in text and adapter is None:
                    adapter = a
            if adapter is None:
                raise GPUUnavailableError(
                    f"{ADAPTER_ENV}={wanted!r} matches none of the adapters wgpu found: {names or 'none'}. "
                    + INSTALL_HINT
                )
        else:
            adapter = wgpu.gpu.request_adapter_sync(power_preference="high-performance")
    except GPUUnavailableError:
        raise
    except Exception as exc:  # wgpu raises RuntimeError or its own errors here
        raise GPUUnavailableError(f"wgpu found no adapter ({exc}). " + INSTALL_HINT) from None
    if adapter is None:
        raise GPUUnavailableError("wgpu found no adapter. " + INSTALL_HINT)
    # timestamp queries, where the adapter has them, let the benchmark read GPU time
    features = [f for f in ("timestamp-query",) if f in adapter.features]
    try:
        device = adapter.request_device_sync(
            required_features=features,
            required_limits={
                "max-storage-buffer-binding-size": adapter.limits["max-storage-buffer-binding-size"],
                "max-buffer-size": adapter.limits["max-buffer-size"],
            },
        )
    except Exception as exc:
        raise GPUUnavailableError(
            f"the adapter {adapter_info(adapter).get('device')} refused a device ({exc}). " + INSTALL_HINT
        ) from None
    return Gpu(adapter=adapter, device=device)


def reset_gpu() -> None:
    """Forget the process-wide device (after a device loss); the next call makes a new one."""
    get_gpu.cache_clear()


def print_info(file=sys.stdout) -> None:
    gpu = get_gpu()
    for k, v in gpu.info.items():
        print(f"{k:>20}: {v}", file=file)
