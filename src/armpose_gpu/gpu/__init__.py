"""GPU side: the device bootstrap and one wrapper class per WGSL kernel."""

from .device import Gpu, GPUUnavailableError, get_gpu, reset_gpu
from .shaders import ShaderCompileError

__all__ = ["GPUUnavailableError", "Gpu", "get_gpu", "reset_gpu", "ShaderCompileError"]
