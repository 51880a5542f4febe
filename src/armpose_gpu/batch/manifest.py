"""The manifest of ``armpose-gpu batch``: the sessions of an archive, checked before any work starts.

JSON::

    {"sessions": [
      {"name": "s01",
       "videos": ["s01/front.mp4", "s01/side.mp4"],      # one per camera, paired by frame index
       "cameras": ["rig/front.json", "rig/side.json"],   # from `armpose-gpu calibrate`, one per video
       "backgrounds": ["s01/bg_front.png", "s01/bg_side.png"],
       "body": "s01/body.json",
       "frame_offsets": [3],                              # optional, one per video after the first
       "poses": "poses.npz"}                              # optional pose set (default: the shipped one)
    ]}

CSV: a header ``session,video,camera,background,body`` (``frame_offset`` and
``poses`` optional), one row per camera; the rows of a session, in the
cameras' order, share its name (``body``, ``poses`` and the first row's empty
``frame_offset`` repeat or stay empty).

Relative paths are relative to the manifest's folder. Every problem of the
sessions' fields and files is reported at once, each naming its session and
field (a manifest that cannot be read as JSON or CSV at all stops at that).
"""

from __future__ import annotations

import csv
import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["Session", "ManifestError", "load_manifest", "FIELDS"]

# field -> (required, kind): "paths" a list of files, "path" one file, "ints" a list of integers
FIELDS = {
    "name": (True, "name"),
    "videos": (True, "paths"),
    "cameras": (True, "paths"),
    "backgrounds": (True, "paths"),
    "body": (True, "path"),
    "frame_offsets": (False, "ints"),
    "poses": (False, "path"),
}
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$")  # a session's outputs go to OUT/<name>/
_RESERVED = {"batch-report.json"}  # what the job itself writes in OUT


class ManifestError(ValueError):
    """A manifest that cannot be run: every problem, each naming its session and field."""


@dataclass
class Session:
    """One recording session: its videos (one per camera), cameras, backgrounds, body and pose set."""

    name: str
    videos: list
    cameras: list
    backgrounds: list
    body: Path
    frame_offsets: list = field(default_factory=list)
    poses: Path | None = None
    frame_count: int | None = None  # the frames that pair (the containers' counts), None where unknown
    fps: float = 30.0

    @property
    def skips(self) -> list:
        """Frames dropped at the start of each video to synchronise them (as ``run --frame-offset``)."""
        offsets = [0, *self.frame_offsets] if self.frame_offsets else [0] * len(self.videos)
        return [k - min(offsets) for k in offsets]

    def digest(self) -> str:
        """What the session's results depend on: its files (path, size, modification time) and offsets."""
        h = hashlib.sha256()
        for p in [*self.videos, *self.cameras, *self.backgrounds, self.body, *([self.poses] if self.poses else [])]:
            files = sorted(Path(p).iterdir()) if Path(p).is_dir() else [Path(p)]  # a folder: each image in it
            for f in files:
                st = f.stat()
                h.update(f"{f.resolve()}\0{st.st_size}\0{st.st_mtime_ns}\0".encode())
        h.update(json.dumps(self.frame_offsets).encode())
        return h.hexdigest()[:16]


def load_manifest(path: str | Path) -> list:
    """The sessions of a manifest (.json or .csv), every file checked; raises ManifestError naming each problem."""
    path = Path(path)
    if not path.is_file():
        raise ManifestError(f"manifest {path} does not exist")
    if path.suffix.lower() not in (".json", ".csv"):
        raise ManifestError(f"manifest {path}: expected a .json or .csv file (see docs/batch.md for both schemas)")
    text = path.read_text(encoding="utf-8-sig", errors="replace")  # -sig: a CSV saved by a spreadsheet
    raw = _from_csv(path, text) if path.suffix.lower() == ".csv" else _from_json(path, text)
    problems: list = []
    sessions = []
    names: set = set()
    for i, entry in enumerate(raw):
        where = f"session {entry.get('name')!r}" if isinstance(entry.get("name"), str) else f"session #{i + 1}"
        before = len(problems)
        s = _session(entry, path.parent, where, problems)
        if s is not None and s.name.lower() in names:
            problems.append(
                f"{where}, field 'name': the name is used by an earlier session (names must differ, also in case)"
            )
        if s is not None and len(problems) == before:
            _check_files(s, where, problems)
        if s is not None:
            names.add(s.name.lower())
            sessions.append(s)
    if not raw:
        problems.append("it lists no sessions")
    if problems:
        shown = problems[:8]
        more = f"; and {len(problems) - 8} more" if len(problems) > 8 else ""
        raise ManifestError(f"manifest {path}: " + "; ".join(shown) + more + ". Nothing was run")
    return sessions


def _from_json(path: Path, text: str) -> list:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ManifestError(f"manifest {path} is not valid JSON: {exc.msg} at line {exc.lineno}") from None
    if not isinstance(data, dict) or not isinstance(data.get("sessions"), list):
        raise ManifestError(f'manifest {path}: expected an object {{"sessions": [...]}} (see docs/batch.md)')
    unknown = sorted(set(data) - {"sessions", "version"})
    if unknown:
        raise ManifestError(f"manifest {path}: unknown top-level field {unknown[0]!r} (expected 'sessions')")
    out = []
    for i, entry in enumerate(data["sessions"]):
        if not isinstance(entry, dict):
            raise ManifestError(f"manifest {path}: session #{i + 1} is a {type(entry).__name__}, expected an object")
        out.append(entry)
    return out


def _from_csv(path: Path, text: str) -> list:
    rows = list(csv.DictReader(text.splitlines()))
    header = set(rows[0]) if rows else set(next(csv.reader(text.splitlines()), []))
    need = {"session", "video", "camera", "background", "body"}
    if not need <= header:
        missing = ", ".join(sorted(need - header))
        raise ManifestError(f"manifest {path}: the CSV header lacks {missing} (see docs/batch.md)")
    unknown = sorted(header - need - {"frame_offset", "poses"})
    if unknown:
        raise ManifestError(f"manifest {path}: unknown CSV column {unknown[0]!r}")
    by_name: dict = {}
    for n, row in enumerate(rows, start=2):
        name = (row.get("session") or "").strip()
        if not name:
            raise ManifestError(f"manifest {path}, line {n}: the field 'session' is empty")
        s = by_name.setdefault(name, {"name": name, "videos": [], "cameras": [], "backgrounds": []})
        s["videos"].append(row["video"])
        s["cameras"].append(row["camera"])
        s["backgrounds"].append(row["background"])
        for key in ("body", "poses"):
            value = (row.get(key) or "").strip()
            if value and s.setdefault(key, value) != value:
                raise ManifestError(f"manifest {path}, line {n}: session {name!r} has two different {key!r} files")
        offset = (row.get("frame_offset") or "").strip()
        if len(s["videos"]) == 1 and offset:
            raise ManifestError(
                f"manifest {path}, line {n}: session {name!r}, field 'frame_offset': the first camera's row takes "
                f"none (an offset is of a video after the first), got {offset!r}"
            )
        if len(s["videos"]) > 1:
            try:
                s.setdefault("frame_offsets", []).append(int(offset or 0))
            except ValueError:
                raise ManifestError(
                    f"manifest {path}, line {n}: session {name!r}, field 'frame_offset': expected an integer, "
                    f"got {offset!r}"
                ) from None
    return list(by_name.values())


def _session(entry: dict, base: Path, where: str, problems: list) -> Session | None:
    """The Session of one manifest entry, its fields' types checked; None if one is wrong."""
    ok = True
    for key in sorted(set(entry) - set(FIELDS)):
        problems.append(f"{where}: unknown field {key!r} (expected {', '.join(FIELDS)})")
        ok = False
    values = {}
    for key, (required, kind) in FIELDS.items():
        if key not in entry or entry[key] is None:
            if required:
                problems.append(f"{where}, field {key!r}: missing")
                ok = False
            continue
        v = entry[key]
        if kind == "name":
            if not isinstance(v, str) or not _NAME.match(v) or v.lower() in _RESERVED:
                problems.append(
                    f"{where}, field 'name': expected letters, digits, '.', '_' or '-' (it names the output "
                    f"folder), got {v!r}"
                )
                ok = False
        elif kind == "path":
            if not isinstance(v, str) or not v.strip():
                problems.append(f"{where}, field {key!r}: expected a file path (a string), got {type(v).__name__}")
                ok = False
            else:
                v = _resolve(base, v)
        elif kind == "paths":
            if not isinstance(v, list) or not v or not all(isinstance(p, str) and p.strip() for p in v):
                problems.append(f"{where}, field {key!r}: expected a non-empty list of file paths")
                ok = False
            else:
                v = [_resolve(base, p) for p in v]
        elif kind == "ints":
            if not isinstance(v, list) or not all(isinstance(k, int) and not isinstance(k, bool) for k in v):
                problems.append(f"{where}, field {key!r}: expected a list of integers (frames), got {v!r}")
                ok = False
        values[key] = v
    if not ok:
        return None
    n = len(values["videos"])
    for key in ("cameras", "backgrounds"):
        if len(values[key]) != n:
            problems.append(
                f"{where}, field {key!r}: {len(values[key])} for {n} video{'s' * (n != 1)}; give one per video, "
                "in the same order"
            )
            ok = False
    offsets = values.get("frame_offsets", [])
    if offsets and len(offsets) != n - 1:
        problems.append(
            f"{where}, field 'frame_offsets': {len(offsets)} given, {n - 1} expected (one per video after the first)"
        )
        ok = False
    for key in ("videos", "cameras"):  # as `run`: one file twice is a mistake, not a rig
        seen = [Path(p).resolve() for p in values[key]]
        if len(set(seen)) < len(seen):
            problems.append(f"{where}, field {key!r}: a file is given twice; give each camera's own")
            ok = False
    if not ok:
        return None
    return Session(
        name=values["name"],
        videos=values["videos"],
        cameras=values["cameras"],
        backgrounds=values["backgrounds"],
        body=values["body"],
        frame_offsets=list(offsets),
        poses=values.get("poses"),
    )


def _resolve(base: Path, p: str) -> Path:
    q = Path(p.strip()).expanduser()
    return q if q.is_absolute() else base / q


def _check_files(s: Session, where: str, problems: list) -> None:
    """Every file of ``s`` exists and loads; the sizes of cameras, backgrounds and videos agree. Sets
    ``s.frame_count`` and ``s.fps`` from the videos."""
    from ..app.video import FrameSource, read_image
    from ..camera.camera import Camera
    from ..model.body import BodyModel
    from ..poses.poseset import PoseSet

    def check(key, p, load):
        if not Path(p).exists():
            problems.append(f"{where}, field {key}: {p} does not exist")
            return None
        try:
            return load(p)
        except Exception as exc:  # any file that does not load is the manifest's problem, said in one line
            text = " ".join(str(exc).split()) or type(exc).__name__
            problems.append(
                f"{where}, field {key}: {p}: {text}" if str(p) not in text else f"{where}, field {key}: {text}"
            )
            return None

    check("'body'", s.body, BodyModel.load)
    if s.poses is not None:
        check("'poses'", s.poses, PoseSet.load)
    counts, fps = [], None
    for v, (video, cam_path, bg_path) in enumerate(zip(s.videos, s.cameras, s.backgrounds)):
        cam = check(f"'cameras[{v}]'", cam_path, Camera.load)
        bg = check(f"'backgrounds[{v}]'", bg_path, read_image)
        src = check(f"'videos[{v}]'", video, FrameSource)
        size = None
        if cam is not None and cam.image_size is not None:
            size = tuple(cam.image_size)
        if bg is not None:
            bg_size = (bg.shape[1], bg.shape[0])
            if size is not None and bg_size != size:
                problems.append(
                    f"{where}, field 'backgrounds[{v}]': {bg_path} is {bg_size[0]}x{bg_size[1]} but its camera "
                    f"{cam_path} is calibrated for {size[0]}x{size[1]}"
                )
            size = size or bg_size
        if src is not None:
            try:
                got = src.frame_size()
            except ValueError as exc:
                problems.append(f"{where}, field 'videos[{v}]': {' '.join(str(exc).split())}")
                got = None
            if got is not None and size is not None and got != size:
                problems.append(
                    f"{where}, field 'videos[{v}]': {video} is {got[0]}x{got[1]} but its camera {cam_path} is "
                    f"calibrated for {size[0]}x{size[1]}"
                )
            counts.append(src.count)
            fps = fps or src.fps
            src.close()
    if counts and None not in counts:
        s.frame_count = max(0, min(c - k for c, k in zip(counts, s.skips)))
    s.fps = fps or 30.0
