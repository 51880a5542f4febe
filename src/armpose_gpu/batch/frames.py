"""A stretch of a session's frames, read from the middle of its videos: what one chunk matches.

A folder of images is indexed by name. A video is positioned by OpenCV's
frame seek (FFmpeg seeks to the key frame before and decodes forward); where
the seek says it did not land on the asked frame, or ``exact`` is asked, the
video is read from its start instead. A seek can land elsewhere and not say
so (some H.264 and variable-frame-rate files): the job compares checksums of
the frames that consecutive chunks both read, and reads a chunk whose frames
differ again with ``exact``. Each step yields
one frame (one camera) or a list of frames, one per camera, paired by index
after the session's ``frame_offsets`` exactly as ``armpose-gpu run`` pairs them.
"""

from __future__ import annotations

from pathlib import Path

import cv2

__all__ = ["read_frames"]


def read_frames(videos: list, skips: list, first: int, stop: int | None, sizes=None, *, exact: bool = False):
    """Paired frames ``first`` .. ``stop - 1`` (``stop`` None: to the end) of ``videos``, each skipping
    ``skips[v]`` frames at its start; one frame per step for one video, else a list. ``sizes[v]`` (w, h), if
    given, is what every frame of video ``v`` must be. Ends at the first video to end. ``exact``: read each
    video from its start instead of seeking."""
    readers = []
    try:
        for v, k, size in zip(videos, skips, sizes or [None] * len(videos)):
            readers.append(_Reader(Path(v), k + first, size, exact))
        i = first
        while stop is None or i < stop:
            frames = [r.next() for r in readers]
            if any(f is None for f in frames):
                return
            yield frames[0] if len(frames) == 1 else frames
            i += 1
    finally:
        for r in readers:
            r.close()


class _Reader:
    """Frames of one video file or image folder from frame ``start`` on."""

    def __init__(self, path: Path, start: int, size, exact: bool = False) -> None:
        from ..app.video import _IMAGE_SUFFIXES

        self.path = path
        self.index = start
        self.size = tuple(size) if size is not None else None
        self._cap = None
        if path.is_dir():
            self.files = sorted(p for p in path.iterdir() if p.suffix.lower() in _IMAGE_SUFFIXES)
            return
        self.files = None
        self._cap = cv2.VideoCapture(str(path))
        if not self._cap.isOpened():
            raise ValueError(f"{path} is not a video OpenCV can open")
        if start > 0:
            if not exact:
                self._cap.set(cv2.CAP_PROP_POS_FRAMES, start)
            if exact or int(round(self._cap.get(cv2.CAP_PROP_POS_FRAMES))) != start:  # read up to it
                self._cap.release()
                self._cap = cv2.VideoCapture(str(path))
                for _ in range(start):
                    if not self._cap.grab():
                        break

    def next(self):
        if self.files is not None:
            if self.index >= len(self.files):
                return None
            from ..app.video import read_image

            frame = read_image(self.files[self.index])
        else:
            ok, frame = self._cap.read()
            if not ok or frame is None:
                return None
        if self.size is not None and (frame.shape[1], frame.shape[0]) != self.size:
            raise ValueError(
                f"{self.path} frame {self.index} is {frame.shape[1]}x{frame.shape[0]} but its camera is calibrated "
                f"for {self.size[0]}x{self.size[1]}"
            )
        self.index += 1
        return frame

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
