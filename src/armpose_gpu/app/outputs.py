"""Output files that a command writes: checked before any work, replaced only on success.

Every file a command writes goes first to a temporary file beside its target
(same folder, so the final rename is atomic on one file system) and is renamed
into place by :meth:`OutputFile.commit` only when the command has succeeded.
A command that fails partway leaves the previous files as they were and no
partial file behind. :func:`plan_outputs` checks all of a command's outputs
before it starts: a folder where a file is meant, a missing folder, two
outputs on one path, an output that is one of the command's inputs (refused
even with ``--force``), an existing file without ``--force``, and a video
container that OpenCV cannot write.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

from .._files import OutputFile, write_text_atomic

__all__ = [
    "OutputError",
    "OutputFile",
    "plan_outputs",
    "check_video_writable",
    "write_text_atomic",
    "staged_folder",
    "VIDEO_SUFFIXES",
]

# containers OpenCV's bundled FFmpeg writes with the mp4v codec
VIDEO_SUFFIXES = (".mp4", ".m4v", ".mov", ".avi", ".mkv")


class OutputError(ValueError):
    """An output path that the command cannot or must not write: the message says which and why."""


def _same_file(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def check_video_writable(path: Path, option: str = "--overlay") -> None:
    """Refuse a video path whose container OpenCV cannot write (tested by opening a writer on a scratch file)."""
    import cv2

    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise OutputError(
            f"{option} {path}: cannot write a video with the extension {path.suffix or '(none)'!r}; "
            f"use one of {', '.join(VIDEO_SUFFIXES)}"
        )
    fd, name = tempfile.mkstemp(prefix=".armpose-probe.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        writer = cv2.VideoWriter(name, cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (64, 48))
        ok = writer.isOpened()
        writer.release()
    finally:
        Path(name).unlink(missing_ok=True)
    if not ok:
        raise OutputError(f"{option} {path}: this OpenCV build cannot write {path.suffix} videos; use .mp4")


def plan_outputs(
    outputs: dict[str, str | Path | None], *, inputs=(), force: bool = False, videos: tuple[str, ...] = ()
) -> dict[str, OutputFile | None]:
    """Check a command's outputs before it starts; returns an :class:`OutputFile` per option (None where not given).

    outputs : option name (as the user typed it, e.g. ``"-o"``) -> path or None
    inputs : paths the command reads; an output on one of them is refused even with ``force``
    videos : the options among ``outputs`` that are videos (their container is checked)
    """
    planned: dict[str, OutputFile | None] = {}
    seen: dict[Path, str] = {}
    input_paths = [Path(p) for p in inputs if p is not None]
    for option, value in outputs.items():
        if value is None or value == "":
            planned[option] = None
            continue
        path = Path(value)
        if path.is_dir():
            raise OutputError(
                f"{option} {path} is a folder; give a file name inside it, e.g. {path / 'out'}{path.suffix}"
            )
        if not path.parent.is_dir():
            raise OutputError(f"{option} {path}: folder {path.parent} does not exist; create it first")
        if not os.access(path.parent, os.W_OK):
            raise OutputError(f"{option} {path}: folder {path.parent} is not writable; choose another place")
        for inp in input_paths:
            if _same_file(path, inp):
                raise OutputError(
                    f"{option} {path} is also an input of this command; writing it would destroy the input "
                    "(choose another output name; --force does not change this)"
                )
        key = path.resolve()
        if key in seen:
            raise OutputError(f"{option} and {seen[key]} are the same file {path}; give each output its own name")
        seen[key] = option
        if path.exists() and not force:
            raise OutputError(
                f"{option} {path} exists; choose another name or pass --force to replace it "
                "(it is replaced only when the command succeeds)"
            )
        if option in videos:
            check_video_writable(path, option)
        planned[option] = OutputFile(path, option)
    return planned


@contextmanager
def staged_folder(out: Path):
    """A hidden folder inside ``out`` for a command that writes a set of files (the demo, a calibration target).

    The command writes into the yielded folder; when it succeeds the files are
    moved into ``out`` (replacing those of the same names); when it fails or is
    interrupted the staged files are removed and ``out`` keeps what it held.
    """
    out = Path(out)
    stage = Path(tempfile.mkdtemp(prefix=".partial-", dir=out))
    try:
        yield stage
        for f in sorted(stage.iterdir()):
            os.replace(f, out / f.name)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
