"""Frame sources for `armpose-gpu run`: a video file OpenCV can read, or a folder of images."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

__all__ = ["FrameSource", "read_image"]

_IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff"}


def read_image(path: str | Path) -> np.ndarray:
    """An image file as (H, W, 3) uint8 BGR, with a clear error when it cannot be read."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"image {path} does not exist")
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError(f"{path} is not an image OpenCV can read")
    return img


class FrameSource:
    """Iterates (H, W, 3) uint8 BGR frames of a video file or of the images in a folder (sorted by name)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if self.path.is_dir():
            self.files = sorted(p for p in self.path.iterdir() if p.suffix.lower() in _IMAGE_SUFFIXES)
            if not self.files:
                raise ValueError(f"folder {self.path} holds no images ({', '.join(sorted(_IMAGE_SUFFIXES))})")
            self.fps = 30.0
            self.count = len(self.files)
            self._cap = None
        elif self.path.is_file():
            self.files = None
            self._cap = cv2.VideoCapture(str(self.path))
            if not self._cap.isOpened():
                raise ValueError(f"{self.path} is not a video OpenCV can open")
            self.fps = self._cap.get(cv2.CAP_PROP_FPS) or 30.0
            n = int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT))
            self.count = n if n > 0 else None
        else:
            raise ValueError(f"video {self.path} does not exist")

    def __iter__(self):
        if self.files is not None:
            for f in self.files:
                yield read_image(f)
            return
        while True:
            ok, frame = self._cap.read()
            if not ok or frame is None:
                break
            yield frame

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
