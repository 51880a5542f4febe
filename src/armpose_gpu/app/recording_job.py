"""`serve`'s recordings started and stopped from the page: one folder per recording, files to download.

``POST /recording`` starts a :class:`RecordingJob`'s recording of the chosen
formats (JSON lines, CSV, BVH, the overlay video) into a new folder under the
server's ``--record-dir``: ``rec-YYYYmmdd-HHMMSS`` (``-2``, ``-3``... when that
name is taken, so no recording replaces another or anything else there). The
matching thread hands it every result; ``POST /recording/stop`` finishes the
files (:class:`~armpose_gpu.app.exports.Recorder` writes each to a temporary
file and renames it into place) and lists them with their download paths,
``GET /recordings/<id>/<file>``. A recording still running when the server
stops is finished the same way: nothing recorded is lost.

A write that fails (the disk is full, the folder was removed) ends the
recording **failed** with the error; the server goes on matching.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

__all__ = ["RecordingJob", "FORMATS", "DEFAULT_FORMATS"]

# format -> the file it is written to in the recording's folder
FORMATS = {"jsonl": "poses.jsonl", "csv": "angles.csv", "bvh": "motion.bvh", "video": "overlay.mp4"}
DEFAULT_FORMATS = ("jsonl", "csv", "bvh")


class RecordingJob:
    """The page's recordings of one server, in folders under ``folder`` (made when the first starts)."""

    def __init__(self, folder, *, body_of, fps: float = 30.0, clock=time.time) -> None:
        self.folder = Path(folder)
        self.body_of = body_of  # the body being served now (a body fit may change it): the BVH's skeleton
        self.fps = float(fps)
        self.clock = clock
        self.recorder = None  # the Recorder while recording
        self.name: str | None = None  # the recording's folder name (its id in the download paths)
        self.formats: tuple = ()
        self.started: float | None = None
        self.stopped: float | None = None
        self.state = "idle"
        self.message = "not recording: choose the formats and press Record"
        self.frames_last = 0  # frames of the last finished recording
        self.done: dict[str, list] = {}  # finished recordings of this server: name -> their files
        self._lock = threading.Lock()

    @property
    def recording(self) -> bool:
        return self.recorder is not None

    @property
    def wants_video(self) -> bool:
        r = self.recorder
        return r is not None and r.video_path is not None

    def start(self, formats=DEFAULT_FORMATS) -> dict:
        """Start recording ``formats`` (names of :data:`FORMATS`); ValueError for an unknown or empty list or
        a recording already running, OSError when the folder cannot be made."""
        from .exports import Recorder

        formats = tuple(dict.fromkeys(formats))  # in the order given, once each
        unknown = [f for f in formats if f not in FORMATS]
        if unknown or not formats:
            raise ValueError(
                f"unknown format(s) {', '.join(map(repr, unknown))}; choose from {', '.join(FORMATS)}"
                if unknown
                else f"no format chosen; choose one or more of {', '.join(FORMATS)}"
            )
        with self._lock:
            if self.recorder is not None:
                raise ValueError(f"already recording into {self.name}; stop it first (POST /recording/stop)")
            if self.folder.exists() and not self.folder.is_dir():
                raise OSError(f"the recordings folder {self.folder} is a file; start serve with another --record-dir")
            self.folder.mkdir(parents=True, exist_ok=True)
            here = self._new_folder()
            paths = {f: here / FORMATS[f] for f in formats}
            try:
                self.recorder = Recorder(
                    body=self.body_of(),
                    fps=self.fps,
                    jsonl=paths.get("jsonl"),
                    csv_path=paths.get("csv"),
                    bvh=paths.get("bvh"),
                    video=paths.get("video"),
                )
            except BaseException:
                here.rmdir()
                raise
            self.name, self.formats = here.name, formats
            self.started, self.stopped = self.clock(), None
            self.state = "recording"
            self.message = f"recording {', '.join(formats)} into {here}"
            return self.to_dict()

    def _new_folder(self) -> Path:
        """A folder of its own: ``mkdir`` without ``exist_ok`` is the check, so two starts never share one."""
        stem = "rec-" + time.strftime("%Y%m%d-%H%M%S", time.localtime(self.clock()))
        for n in range(1, 1000):
            path = self.folder / (stem if n == 1 else f"{stem}-{n}")
            try:
                path.mkdir()
                return path
            except FileExistsError:
                continue
        raise OSError(f"{self.folder} has 999 recordings of {stem}; remove some")

    def write(self, result, *, time: float, frame=None, overlay=None) -> None:
        """One result (from the matching thread); a failed write ends the recording, never the matching."""
        with self._lock:
            if self.recorder is None:
                return
            try:
                self.recorder.write(result, time=time, frame=frame, overlay=overlay)
            except (OSError, ValueError) as exc:
                self._finish(commit=True, failed=f"{type(exc).__name__}: {exc}")

    def stop(self) -> dict:
        """Finish the files and list them; ValueError when nothing is recording."""
        with self._lock:
            if self.recorder is None:
                raise ValueError("not recording: POST /recording starts one")
            self._finish(commit=True)
            return self.to_dict()

    def close(self) -> None:
        """The server stops: a running recording is finished and kept."""
        with self._lock:
            if self.recorder is not None:
                self._finish(commit=True)

    def _finish(self, *, commit: bool, failed: str | None = None) -> None:
        recorder, self.recorder = self.recorder, None
        self.stopped = self.clock()
        frames = recorder.count
        try:
            recorder.close(commit=commit)
        except (OSError, ValueError) as exc:
            failed = failed or f"{type(exc).__name__}: {exc}"
        here = self.folder / self.name
        files = [
            {"name": FORMATS[f], "format": f, "bytes": (here / FORMATS[f]).stat().st_size}
            for f in self.formats
            if (here / FORMATS[f]).is_file()
        ]
        self.done[self.name] = files
        self.frames_last = frames
        if failed:
            self.state, self.message = "failed", f"the recording stopped after {frames} frames: {failed}"
        else:
            self.state, self.message = "stopped", f"recorded {frames} frames into {here}"

    def file(self, name: str, filename: str) -> Path | None:
        """A finished recording's file by its folder and file name, or None (only what this server wrote)."""
        for f in self.done.get(name, []):
            if f["name"] == filename:
                return self.folder / name / filename
        return None

    def to_dict(self) -> dict:
        out = {
            "state": self.state,
            "message": self.message,
            "formats_available": list(FORMATS),
            "folder": str(self.folder),
        }
        if self.name is not None:
            out["recording"] = self.name
            out["formats"] = list(self.formats)
            end = self.stopped if self.stopped is not None else self.clock()
            out["seconds"] = round(end - self.started, 2)
            out["frames"] = self.recorder.count if self.recorder is not None else self.frames_last
        if self.recorder is None and self.name in self.done:
            out["files"] = [{**f, "url": f"/recordings/{self.name}/{f['name']}"} for f in self.done[self.name]]
        return out
