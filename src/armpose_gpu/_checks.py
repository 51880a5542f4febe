"""Argument checks at the public boundary, with messages that say what to do."""

from __future__ import annotations

import numpy as np

__all__ = ["as_array", "check_image", "check_finite_positive", "check_backend", "check_working_camera", "read_json"]


def read_json(path, what: str, missing_hint: str = ""):
    """The JSON in ``path``; ``ValueError`` naming ``what`` when it is missing or not JSON."""
    import json
    from pathlib import Path

    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{what} {path} does not exist{missing_hint}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{what} {path} is not valid JSON: {exc}") from None


BACKENDS = ("wgpu", "numpy")


def check_backend(backend) -> str:
    """The backend's name: ``backend`` is a name or a backend object (:mod:`armpose_gpu.backend`)."""
    name = getattr(backend, "name", backend)
    if not isinstance(name, str) or name not in BACKENDS:
        raise ValueError(f"backend must be 'wgpu' or 'numpy', got {backend!r}")
    return name


def check_working_camera(camera) -> None:
    if camera.image_size is None:
        raise ValueError("the camera needs image_size=(width, height) (the working resolution)")


def as_array(value, name: str, shape: tuple, *, dtype=np.float64) -> np.ndarray:
    """``value`` as an array of ``shape``; ``None`` in ``shape`` matches any size.

    Raises ``ValueError`` naming the expected shape, or when a value is not finite.
    """
    try:
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array of shape {_fmt(shape)}: {exc}") from None
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        raise ValueError(f"{name} must have shape {_fmt(shape)}, got {arr.shape}")
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr


def check_image(frame, name: str = "frame", *, size: tuple[int, int] | None = None) -> np.ndarray:
    """Check a (H, W, 3) uint8 BGR image; ``size`` is (width, height) if given."""
    if not isinstance(frame, np.ndarray):
        raise ValueError(f"{name} must be a numpy array of shape (H, W, 3) and dtype uint8, got {type(frame).__name__}")
    if frame.ndim != 3 or frame.shape[2] != 3:
        raise ValueError(f"{name} must have shape (H, W, 3) (a BGR colour image), got {frame.shape}")
    if frame.dtype != np.uint8:
        raise ValueError(f"{name} must have dtype uint8 (8-bit BGR as OpenCV reads it), got {frame.dtype}")
    if frame.shape[0] == 0 or frame.shape[1] == 0:
        raise ValueError(f"{name} is empty (shape {frame.shape})")
    if size is not None and (frame.shape[1], frame.shape[0]) != tuple(size):
        raise ValueError(
            f"{name} is {frame.shape[1]}x{frame.shape[0]} but {size[0]}x{size[1]} was expected; "
            "frames, background and camera calibration must share one resolution"
        )
    return frame


def check_finite_positive(name: str, value, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    if v < 0 or (v == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be {bound} (metres), got {v}")
    return v


def _fmt(shape: tuple) -> str:
    return "(" + ", ".join("N" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
