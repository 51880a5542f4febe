"""WGSL sources from the installed package, loaded once and cached.

The ``shaders/`` folder at the top of the repository is installed as the
package ``armpose_gpu.shaders``. When a shader fails to compile, its source is
printed to stderr with line numbers and the error names the file.
"""

from __future__ import annotations

import re
import sys
from functools import cache
from importlib import resources

import numpy as np

__all__ = ["load_source", "compile_shader", "ShaderCompileError", "numbered", "struct_layout"]


class ShaderCompileError(RuntimeError):
    """A WGSL module failed to compile; the message holds the compiler's words."""


@cache
def load_source(name: str) -> str:
    """The text of ``shaders/<name>.wgsl`` as installed with the package."""
    try:
        return resources.files("armpose_gpu.shaders").joinpath(f"{name}.wgsl").read_text()
    except FileNotFoundError:
        raise ShaderCompileError(
            f"shader {name}.wgsl is not installed with armpose_gpu; reinstall the package (pip install .)"
        ) from None


def numbered(source: str) -> str:
    return "\n".join(f"{i:4d}| {line}" for i, line in enumerate(source.splitlines(), 1))


def compile_shader(device, name: str, source: str | None = None):
    """A shader module for ``shaders/<name>.wgsl`` (or ``source``)."""
    code = load_source(name) if source is None else source
    try:
        return device.create_shader_module(label=name, code=code)
    except Exception as exc:
        print(f"--- {name}.wgsl failed to compile ---\n{numbered(code)}\n--- end of {name}.wgsl ---", file=sys.stderr)
        raise ShaderCompileError(f"{name}.wgsl failed to compile: {exc}") from None


# -- uniform layout checks ---------------------------------------------------------
_WGSL_TYPES = {  # type -> (size, align) per WGSL's host-shareable layout rules
    "f32": (4, 4),
    "u32": (4, 4),
    "i32": (4, 4),
    "vec2<f32>": (8, 8),
    "vec2<u32>": (8, 8),
    "vec2<i32>": (8, 8),
    "vec3<f32>": (12, 16),
    "vec3<u32>": (12, 16),
    "vec3<i32>": (12, 16),
    "vec4<f32>": (16, 16),
    "vec4<u32>": (16, 16),
    "vec4<i32>": (16, 16),
}


def struct_layout(source: str, struct: str) -> list[tuple[str, int, int]]:
    """(field, offset, size) of a WGSL struct of scalars and vectors, by WGSL's rules."""
    m = re.search(r"struct\s+" + re.escape(struct) + r"\s*\{(.*?)\}", source, re.S)
    if m is None:
        raise ValueError(f"struct {struct} not found")
    fields = []
    offset = 0
    body = re.sub(r"//[^\n]*", "", m.group(1))
    for name, typ in re.findall(r"(\w+)\s*:\s*(array<[\w<>]+,\s*\d+>|[\w<>]+)\s*,?", body):
        arr = re.fullmatch(r"array<([\w<>]+),\s*(\d+)>", typ)
        if arr:
            esize, align = _WGSL_TYPES[arr.group(1)]
            stride = -(-esize // align) * align
            size = stride * int(arr.group(2))
        else:
            size, align = _WGSL_TYPES[typ]
        offset = -(-offset // align) * align
        fields.append((name, offset, size))
        offset += size
    return fields


def check_uniform_dtype(source: str, struct: str, dtype: np.dtype) -> None:
    """Raise if a NumPy structured dtype does not lay out like the WGSL struct."""
    wgsl = struct_layout(source, struct)
    host = [(n, dtype.fields[n][1], dtype.fields[n][0].itemsize) for n in dtype.names]
    if wgsl != host:
        raise AssertionError(f"uniform {struct} differs between WGSL {wgsl} and host {host}")
    end = wgsl[-1][1] + wgsl[-1][2]
    if dtype.itemsize != -(-end // 16) * 16:
        raise AssertionError(f"uniform {struct}: host size {dtype.itemsize}, WGSL size {-(-end // 16) * 16}")
