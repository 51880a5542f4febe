"""Frame sources for `armpose-gpu run`: a video file OpenCV can read, or a folder of images."""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import cv2
import numpy as np

# FFmpeg's own log lines ("File ended prematurely") would stand between the
# progress bar and the command's one-line report of a truncated video; read
# when OpenCV opens its first video
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

__all__ = ["FrameSource", "PairedFrames", "read_image", "image_incomplete"]

_IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff"}


def read_image(path: str | Path, *, strict: bool = True) -> np.ndarray:
    """An image file as (H, W, 3) uint8 BGR, with a clear error when it cannot be read.

    ``strict`` (the default): also refuse a file that does not decode completely
    (a JPEG or PNG cut short, which OpenCV's ``imread`` fills in with grey after
    printing only "Premature end of JPEG file"); see :func:`image_incomplete`.
    Every command reads its images (backgrounds, photos, frames of a folder) so.
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path} is a folder, not an image")
    if not path.is_file():
        raise ValueError(f"image {path} does not exist")
    if path.stat().st_size == 0:
        raise ValueError(f"image {path} is empty (0 bytes)")
    if not strict:
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is None:
            raise ValueError(f"{path} is not an image OpenCV can read")
        return img
    data = path.read_bytes()
    problem = image_incomplete(data)
    if problem:
        raise ValueError(f"{path} is truncated or damaged ({problem}); copy or export the image again")
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError(f"{path} is not an image OpenCV can read")
    return img


def image_incomplete(data: bytes) -> str | None:
    """Why the bytes of a JPEG, PNG or BMP file cannot decode completely, or None when they can.

    JPEG: the segments are walked to the scan, and the end-of-image marker FFD9
    must follow it (an EXIF thumbnail's own FFD9 inside APP1 does not count).
    PNG: every chunk must be whole with a correct CRC, up to IEND. BMP: the
    file must hold the pixel array its header declares. Other formats are left
    to the decoder (None).
    """
    if data[:2] == b"\xff\xd8":
        return _jpeg_incomplete(data)
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return _png_incomplete(data)
    if data[:2] == b"BM" and len(data) >= 30:
        return _bmp_incomplete(data)
    return None


def _jpeg_incomplete(data: bytes) -> str | None:
    i = 2
    while True:
        while i < len(data) and data[i] == 0xFF and i + 1 < len(data) and data[i + 1] == 0xFF:
            i += 1  # fill bytes
        if i + 4 > len(data):
            return "the JPEG ends inside its headers"
        if data[i] != 0xFF:
            return f"the JPEG has no segment marker at byte {i}"
        marker = data[i + 1]
        if marker == 0xD9:
            return "the JPEG ends before its image data"
        if 0xD0 <= marker <= 0xD7 or marker == 0x01:
            i += 2
            continue
        (length,) = struct.unpack(">H", data[i + 2 : i + 4])
        if i + 2 + length > len(data):
            return "the JPEG ends inside a header segment"
        i += 2 + length
        if marker == 0xDA:  # start of scan: the entropy-coded data follow
            break
    if data.rfind(b"\xff\xd9", i) < 0:
        return "the JPEG has no end-of-image marker FFD9: the file was cut short"
    return None


def _png_incomplete(data: bytes) -> str | None:
    i = 8
    while True:
        if i + 12 > len(data):
            return "the PNG ends before its IEND chunk: the file was cut short"
        length, kind = struct.unpack(">I4s", data[i : i + 8])
        end = i + 12 + length
        if end > len(data):
            return f"the PNG ends inside its {kind.decode('latin-1')} chunk: the file was cut short"
        (crc,) = struct.unpack(">I", data[end - 4 : end])
        if zlib.crc32(data[i + 4 : end - 4]) & 0xFFFFFFFF != crc:
            return f"the PNG's {kind.decode('latin-1')} chunk has a wrong checksum"
        if kind == b"IEND":
            return None
        i = end


def _bmp_incomplete(data: bytes) -> str | None:
    if len(data) < 18:
        return "the BMP ends inside its file header: the file was cut short"
    offset = struct.unpack("<I", data[10:14])[0]
    header = struct.unpack("<I", data[14:18])[0]
    if header >= 40:
        if len(data) < 34:
            return "the BMP ends inside its info header: the file was cut short"
        w, h, _, bits, compression = struct.unpack("<iiHHI", data[18:34])
        if compression == 0 and w > 0 and bits in (1, 4, 8, 16, 24, 32):
            stride = ((w * bits + 31) // 32) * 4
            if offset + stride * abs(h) > len(data):
                return "the BMP holds fewer pixels than its header declares: the file was cut short"
    return None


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

    def frame_size(self) -> tuple[int, int] | None:
        """(width, height) of the frames: the folder's first image, or what the video's container says (None
        where it says nothing)."""
        if self.files is not None:
            img = read_image(self.files[0])
            return img.shape[1], img.shape[0]
        w, h = int(self._cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(self._cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        return (w, h) if w > 0 and h > 0 else None

    def __iter__(self):
        if self.files is not None:
            first = None
            for f in self.files:
                img = read_image(f)
                if first is None:
                    first = (f, img.shape[1], img.shape[0])
                elif (img.shape[1], img.shape[0]) != first[1:]:
                    raise ValueError(
                        f"{f} is {img.shape[1]}x{img.shape[0]} but the folder's first image {first[0].name} is "
                        f"{first[1]}x{first[2]}; every image of a folder must have the camera's size"
                    )
                yield img
            return
        while True:
            ok, frame = self._cap.read()
            if not ok or frame is None:
                break
            yield frame

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()


class PairedFrames:
    """Synchronised frames of several sources, paired by frame index: each step yields a list, one frame per
    source in the given order. ``skips[v]`` frames are dropped at the start of source ``v`` (to synchronise
    them); the pairing stops at the first source to end. ``sizes[v]`` (w, h), if given, is what every frame of
    source ``v`` must be (its camera's size); ``names[v]`` names that camera in the error.

    Quacks like a :class:`FrameSource` for :func:`~armpose_gpu.app.commands.run.process_video`: ``path``
    (the first source's), ``fps`` (the first source's), ``count`` (the frames that pair, where every
    container lists its count), ``close()``; ``ended`` names the source that ended the pairing.
    """

    def __init__(self, sources: list, skips=None, sizes=None, names=None) -> None:
        self.sources = list(sources)
        n = len(self.sources)
        self.skips = [0] * n if skips is None else [int(k) for k in skips]
        self.sizes = [None] * n if sizes is None else list(sizes)
        self.names = [None] * n if names is None else list(names)
        self.path = self.sources[0].path
        self.fps = self.sources[0].fps
        counts = [s.count for s in self.sources]
        self.counts = [None if c is None else max(c - k, 0) for c, k in zip(counts, self.skips)]
        self.count = None if None in self.counts else min(self.counts)
        self.ended = None

    def shortest(self):
        """(the source that pairs the fewest frames, its count, the longest count) where every count is known and
        they differ; else None."""
        if self.count is None or len(set(self.counts)) == 1:
            return None
        v = self.counts.index(self.count)
        return self.sources[v], self.count, max(self.counts)

    def _frames(self, v: int):
        src, size = self.sources[v], self.sizes[v]
        for i, frame in enumerate(src):
            if i < self.skips[v]:
                continue
            if size is not None and (frame.shape[1], frame.shape[0]) != tuple(size):
                cam = f" ({self.names[v]})" if self.names[v] else ""
                raise ValueError(
                    f"{src.path} frame {i} is {frame.shape[1]}x{frame.shape[0]} but its camera{cam} is calibrated "
                    f"for {size[0]}x{size[1]}; give the videos in the order of the --camera files, each at its "
                    "camera's size"
                )
            yield frame

    def __iter__(self):
        its = [self._frames(v) for v in range(len(self.sources))]
        while True:
            frames = []
            for v, it in enumerate(its):
                frame = next(it, None)
                if frame is None:
                    self.ended = self.sources[v]
                    return
                frames.append(frame)
            yield frames

    def close(self) -> None:
        for s in self.sources:
            s.close()
