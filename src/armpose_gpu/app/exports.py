"""Recording results: JSON lines, a CSV of joint angles, a BVH of the arm motion, an overlay video.

The BVH skeleton has the body model's link lengths (centimetres, as the CMU
files and most importers expect): ``Waist`` (root, at the world origin) with
``LeftShoulder -> LeftElbow -> LeftWrist`` (End Site at the hand tip), the
same on the right, and a ``Neck`` with the head as End Site. Its rest pose
(all channels 0) is the model's: arms hanging straight down. Each joint has
the channels ``Zrotation Xrotation Yrotation``, applied in that order
(intrinsic), in degrees: the shoulder's rotation is the estimate's
quaternion, the elbow's is ``Xrotation = -flexion`` (flexion brings the
forearm forward, +Z). Frames where an arm was not found repeat its last pose.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from ..model import quaternion as quat
from ..model.body import BodyModel
from ..model.pose import ELBOW, SHOULDER
from .outputs import OutputFile

__all__ = ["Recorder", "bvh_text", "euler_zxy", "matrix_zxy"]


def euler_zxy(R: np.ndarray) -> np.ndarray:
    """Angles (z, x, y) in radians with ``R = Rz(z) @ Rx(x) @ Ry(y)``."""
    x = np.arcsin(np.clip(R[..., 2, 1], -1.0, 1.0))
    z = np.arctan2(-R[..., 0, 1], R[..., 1, 1])
    y = np.arctan2(-R[..., 2, 0], R[..., 2, 2])
    return np.stack([z, x, y], axis=-1)


def matrix_zxy(angles: np.ndarray) -> np.ndarray:
    """``Rz(z) @ Rx(x) @ Ry(y)`` for angles (..., 3) = (z, x, y) in radians."""
    z, x, y = np.moveaxis(np.asarray(angles, dtype=np.float64), -1, 0)
    cz, sz, cx, sx, cy, sy = np.cos(z), np.sin(z), np.cos(x), np.sin(x), np.cos(y), np.sin(y)
    return np.stack(
        [
            np.stack([cz * cy - sz * sx * sy, -sz * cx, cz * sy + sz * sx * cy], -1),
            np.stack([sz * cy + cz * sx * sy, cz * cx, sz * sy - cz * sx * cy], -1),
            np.stack([-cx * sy, sx, cx * cy], -1),
        ],
        -2,
    )


def bvh_text(body: BodyModel, poses: np.ndarray, fps: float) -> str:
    """A BVH file of the arm motion ``poses`` (N, 10)."""
    cm = 100.0
    lines = [
        "HIERARCHY",
        "ROOT Waist",
        "{",
        "  OFFSET 0.000000 0.000000 0.000000",
        "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
    ]
    for side, sign in (("Left", 1.0), ("Right", -1.0)):
        sx = sign * body.shoulder_width / 2 * cm
        lines += [
            f"  JOINT {side}Shoulder",
            "  {",
            f"    OFFSET {sx:.6f} {body.shoulder_height * cm:.6f} 0.000000",
            "    CHANNELS 3 Zrotation Xrotation Yrotation",
            f"    JOINT {side}Elbow",
            "    {",
            f"      OFFSET 0.000000 {-body.upper_arm_length * cm:.6f} 0.000000",
            "      CHANNELS 3 Zrotation Xrotation Yrotation",
            f"      JOINT {side}Wrist",
            "      {",
            f"        OFFSET 0.000000 {-body.forearm_length * cm:.6f} 0.000000",
            "        CHANNELS 3 Zrotation Xrotation Yrotation",
            "        End Site",
            "        {",
            f"          OFFSET 0.000000 {-body.hand_length * cm:.6f} 0.000000",
            "        }",
            "      }",
            "    }",
            "  }",
        ]
    neck = (body.shoulder_height + body.torso_top) * cm
    lines += [
        "  JOINT Neck",
        "  {",
        f"    OFFSET 0.000000 {neck:.6f} 0.000000",
        "    CHANNELS 3 Zrotation Xrotation Yrotation",
        "    End Site",
        "    {",
        f"      OFFSET 0.000000 {(body.neck_length + body.head_height) * cm:.6f} 0.000000",
        "    }",
        "  }",
        "}",
    ]
    lines += ["MOTION", f"Frames: {len(poses)}", f"Frame Time: {1.0 / fps:.7f}"]
    for p in poses:
        row = [0.0] * 6
        for s in range(2):
            ang = np.degrees(euler_zxy(quat.to_matrix(p[SHOULDER[s]])))
            row += [*ang, 0.0, -np.degrees(p[ELBOW[s]]), 0.0, 0.0, 0.0, 0.0]
        row += [0.0, 0.0, 0.0]
        lines.append(" ".join(f"{v:.6f}" for v in row))
    return "\n".join(lines) + "\n"


class Recorder:
    """Writes results as they come; any of the outputs may be None. Call :meth:`close` at the end.

    Each output is written to a temporary file beside it (see :mod:`.outputs`)
    and renamed into place by ``close()``; ``close(commit=False)`` (a run that
    failed) removes the temporary files and leaves the targets as they were.
    """

    CSV_FIELDS = ["frame", "time"] + [
        f"{side}_{k}"
        for side in ("left", "right")
        for k in ("found", "status", "qw", "qx", "qy", "qz", "elbow_deg", "wrist_x", "wrist_y", "wrist_z", "score")
    ]

    def __init__(self, *, body: BodyModel, fps: float = 30.0, jsonl=None, csv_path=None, bvh=None, video=None) -> None:
        self.body = body
        self.fps = float(fps)
        by_arg = dict(zip(("jsonl", "csv", "bvh", "video"), (jsonl, csv_path, bvh, video)))
        files = {k: OutputFile(Path(v)) for k, v in by_arg.items() if v}
        self._outputs = list(files.values())
        self._jsonl = self._csv_file = self._writer = None
        try:
            self._jsonl = open(files["jsonl"].open_temp(), "w") if "jsonl" in files else None
            self._csv_file = open(files["csv"].open_temp(), "w", newline="") if "csv" in files else None
            self._bvh_temp = files["bvh"].open_temp() if "bvh" in files else None
            self._video_temp = files["video"].open_temp() if "video" in files else None
        except BaseException:
            self._discard()
            raise
        self._csv = csv.DictWriter(self._csv_file, self.CSV_FIELDS) if self._csv_file else None
        if self._csv:
            self._csv.writeheader()
        self.bvh_path = Path(bvh) if bvh else None
        self._poses: list[np.ndarray] = []
        self._last = np.array([1.0, 0, 0, 0, 1, 0, 0, 0, 0, 0])
        self.video_path = Path(video) if video else None
        self._writer = None
        self.count = 0
        self.closed = False

    def write(self, result, *, time: float, frame: np.ndarray | None = None, overlay: np.ndarray | None = None) -> None:
        d = result.to_dict()
        if self._jsonl:
            self._jsonl.write(json.dumps({"time": time, **d}) + "\n")
        if self._csv:
            row = {"frame": d["frame"], "time": f"{time:.4f}"}
            for side in ("left", "right"):
                a = d[side]
                q = a["shoulder_quat"] or [None] * 4
                w = a["joints3d"].get("wrist", [None] * 3)
                row.update(
                    {
                        f"{side}_found": int(a["found"]),
                        f"{side}_status": a["status"],
                        f"{side}_qw": q[0],
                        f"{side}_qx": q[1],
                        f"{side}_qy": q[2],
                        f"{side}_qz": q[3],
                        f"{side}_elbow_deg": None if a["elbow_angle"] is None else np.degrees(a["elbow_angle"]),
                        f"{side}_wrist_x": w[0],
                        f"{side}_wrist_y": w[1],
                        f"{side}_wrist_z": w[2],
                        f"{side}_score": a["score"],
                    }
                )
            self._csv.writerow(row)
        if self.bvh_path:
            p = result.pose_array()
            p = np.where(np.isnan(p), self._last, p)
            self._last = p
            self._poses.append(p)
        if self.video_path is not None and (overlay is not None or frame is not None):
            import cv2

            img = overlay if overlay is not None else frame
            if self._writer is None:
                self._writer = cv2.VideoWriter(
                    str(self._video_temp), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, (img.shape[1], img.shape[0])
                )
                if not self._writer.isOpened():
                    raise OSError(f"OpenCV cannot write the video {self.video_path}; use an .mp4 file")
            self._writer.write(img)
        self.count += 1

    def _close_files(self) -> None:
        if self._jsonl:
            self._jsonl.close()
        if self._csv_file:
            self._csv_file.close()
        if self._writer is not None:
            self._writer.release()
            self._writer = None

    def _discard(self) -> None:
        for out in self._outputs:
            out.discard()

    def close(self, *, commit: bool = True) -> None:
        """Finish the files; ``commit`` moves them onto their targets, otherwise they are removed."""
        if self.closed:
            return
        self.closed = True
        try:
            self._close_files()
            if commit and self._bvh_temp is not None:
                self._bvh_temp.write_text(bvh_text(self.body, np.array(self._poses).reshape(-1, 10), self.fps))
        except BaseException:
            self._discard()
            raise
        if not commit:
            self._discard()
            return
        for out in self._outputs:
            out.commit()
