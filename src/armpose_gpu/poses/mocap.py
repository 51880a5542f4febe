"""Motion-capture import: BVH files retargeted to the 8-DOF arm model (paper 2.2).

The BVH reader is our own, small and vectorised: the PyPI readers either
parse one value at a time in Python (``bvh``) or build per-joint, per-frame
transform objects (``bvhio``), which is slow for the 100-joint CC3 rigs and
brings dependencies; here forward kinematics runs as NumPy over all frames.
Rotation convention (verified on both skeleton conventions of the shipped CMU
clips): ``world = parent_world @ R_ch1 @ R_ch2 @ R_ch3``, channels applied in
file order, intrinsic, degrees; positions ``parent_pos + parent_world @ (offset
+ translation channels)``.

Retargeting uses joint positions only, not the clip's Euler angles (which
mean different things per rig): a chest frame is built from the shoulder
joints and the hips (x: right shoulder -> left shoulder, y: hips -> shoulders
made orthogonal, z = x cross y, facing forward), so the dancer's torso
motion is removed; the upper-arm and forearm directions in that frame give
the elbow flexion (their angle) and the shoulder quaternion (the upper arm
direction, with the twist taken from the plane of the forearm when the
elbow is bent). The subject's link lengths come from the BodyModel, never
from the clip.
"""

from __future__ import annotations

import gzip
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..model.pose import ELBOW, POSE_WIDTH, SHOULDER, arm_from_directions, mirror_poses

__all__ = [
    "BvhClip",
    "read_bvh",
    "read_bvh_text",
    "read_joint_map",
    "bvh_clips",
    "clip_name",
    "retarget",
    "ArmTrack",
    "arm_track",
    "JOINT_NAMES",
]

# candidate names per role, first match wins (case-insensitive); extend with joint_map=
JOINT_NAMES = {
    ("left", "shoulder"): [
        "lShldr",
        "CC_Base_L_Upperarm",
        "LeftArm",
        "LeftUpArm",
        "L_UpperArm",
        "upperarm_l",
        "mixamorig:LeftArm",
        "LeftShoulder",
    ],
    ("left", "elbow"): [
        "lForeArm",
        "CC_Base_L_Forearm",
        "LeftForeArm",
        "LeftLowArm",
        "L_Forearm",
        "lowerarm_l",
        "mixamorig:LeftForeArm",
    ],
    ("left", "wrist"): ["lHand", "CC_Base_L_Hand", "LeftHand", "L_Hand", "hand_l", "mixamorig:LeftHand"],
    ("right", "shoulder"): [
        "rShldr",
        "CC_Base_R_Upperarm",
        "RightArm",
        "RightUpArm",
        "R_UpperArm",
        "upperarm_r",
        "mixamorig:RightArm",
        "RightShoulder",
    ],
    ("right", "elbow"): [
        "rForeArm",
        "CC_Base_R_Forearm",
        "RightForeArm",
        "RightLowArm",
        "R_Forearm",
        "lowerarm_r",
        "mixamorig:RightForeArm",
    ],
    ("right", "wrist"): ["rHand", "CC_Base_R_Hand", "RightHand", "R_Hand", "hand_r", "mixamorig:RightHand"],
}

_AXES = {"X": 0, "Y": 1, "Z": 2}


@dataclass
class BvhClip:
    """A parsed BVH file."""

    path: str
    names: list[str]
    parents: np.ndarray  # (J,) int, -1 for the root
    offsets: np.ndarray  # (J, 3)
    channels: list[list[str]]  # per joint, e.g. ["Zrotation", "Xrotation", "Yrotation"]
    channel_start: np.ndarray  # (J,) index of each joint's first channel in a frame row
    motion: np.ndarray  # (F, C)
    frame_time: float

    @property
    def n_frames(self) -> int:
        return len(self.motion)

    def index(self, name: str) -> int:
        lower = [n.lower() for n in self.names]
        try:
            return lower.index(name.lower())
        except ValueError:
            raise KeyError(name) from None

    def world(self) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics: world positions (F, J, 3) and rotations (F, J, 3, 3)."""
        f = self.n_frames
        j = len(self.names)
        pos = np.zeros((f, j, 3))
        rot = np.zeros((f, j, 3, 3))
        for k in range(j):
            local_r = np.broadcast_to(np.eye(3), (f, 3, 3)).copy()
            trans = np.zeros((f, 3))
            for c, ch in enumerate(self.channels[k]):
                values = self.motion[:, self.channel_start[k] + c]
                axis = _AXES[ch[0].upper()]
                if ch[1:].lower() == "position":
                    trans[:, axis] = values
                else:
                    local_r = local_r @ _axis_rotation(axis, np.radians(values))
            p = self.parents[k]
            if p < 0:
                rot[:, k] = local_r
                pos[:, k] = self.offsets[k] + trans
            else:
                rot[:, k] = rot[:, p] @ local_r
                pos[:, k] = pos[:, p] + np.einsum("fij,fj->fi", rot[:, p], self.offsets[k] + trans)
        return pos, rot


def _axis_rotation(axis: int, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    m = np.zeros(angle.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    m[..., axis, axis] = 1
    m[..., i, i] = c
    m[..., j, j] = c
    m[..., i, j] = -s
    m[..., j, i] = s
    return m


class BvhError(ValueError):
    """A BVH file that cannot be read; the message names the file and the line."""


def read_bvh_text(path: str | Path) -> str:
    """The text of a BVH file, plain (``.bvh``) or gzip-compressed (``.bvh.gz``)."""
    path = Path(path)
    try:
        if path.suffix == ".gz":
            with gzip.open(path, "rt", encoding="utf-8", errors="strict") as f:
                return f.read()
        return path.read_text(errors="strict")
    except FileNotFoundError:
        raise BvhError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise BvhError(f"{path}: is a folder; give the BVH files in it") from None
    except (OSError, EOFError, UnicodeDecodeError) as exc:
        raise BvhError(f"{path}: cannot be read as text ({exc})") from None


def bvh_clips(folder: str | Path) -> list[Path]:
    """The BVH clips of a folder (``*.bvh`` and ``*.bvh.gz``), sorted by name."""
    folder = Path(folder)
    return sorted([*folder.glob("*.bvh"), *folder.glob("*.bvh.gz")], key=lambda p: p.name)


def clip_name(path: str | Path) -> str:
    """A clip's file name without the compression suffix (``a.bvh.gz`` -> ``a.bvh``)."""
    name = Path(path).name
    return name[:-3] if name.endswith(".bvh.gz") else name


def read_joint_map(path: str | Path) -> dict:
    """A joint map file: JSON ``{"left shoulder": "LeftArm", ...}`` -> ``{("left", "shoulder"): "LeftArm", ...}``."""
    from .._checks import read_json

    data = read_json(path, "joint map")
    roles = [f"{s} {r}" for s, r in JOINT_NAMES]
    if not isinstance(data, dict) or not data:
        raise ValueError(
            f'joint map {path} must be a JSON object such as {{"left shoulder": "LeftArm"}}; keys: {", ".join(roles)}'
        )
    out = {}
    for key, name in data.items():
        if key not in roles:
            raise ValueError(f"joint map {path}: unknown key {key!r}; the keys are {', '.join(roles)}")
        if not isinstance(name, str) or not name:
            raise ValueError(f"joint map {path}: {key!r} must name a joint of the BVH file, got {name!r}")
        side, role = key.split()
        out[(side, role)] = name
    return out


def read_bvh(path: str | Path) -> BvhClip:
    """Parse a BVH file (HIERARCHY and MOTION)."""
    path = Path(path)
    text = read_bvh_text(path)
    head, sep, motion_text = text.partition("MOTION")
    if not sep or "HIERARCHY" not in head:
        raise BvhError(f"{path}: not a BVH file (it needs a HIERARCHY and a MOTION section)")
    tokens = head.split()
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[list[str]] = []
    stack: list[int] = []
    i = tokens.index("HIERARCHY") + 1
    pending: int | None = None
    try:
        while i < len(tokens):
            t = tokens[i]
            if t in ("ROOT", "JOINT"):
                names.append(tokens[i + 1])
                parents.append(stack[-1] if stack else -1)
                offsets.append([0.0, 0.0, 0.0])
                channels.append([])
                pending = len(names) - 1
                i += 2
            elif t == "End":  # End Site: skip its block
                depth = 0
                i += 2
                while True:
                    if tokens[i] == "{":
                        depth += 1
                    elif tokens[i] == "}":
                        depth -= 1
                        if depth == 0:
                            break
                    i += 1
                i += 1
            elif t == "{":
                if pending is None:
                    raise BvhError(f"{path}: '{{' without a joint")
                stack.append(pending)
                pending = None
                i += 1
            elif t == "}":
                stack.pop()
                i += 1
            elif t == "OFFSET":
                offsets[stack[-1]] = [float(v) for v in tokens[i + 1 : i + 4]]
                i += 4
            elif t == "CHANNELS":
                n = int(tokens[i + 1])
                chans = tokens[i + 2 : i + 2 + n]
                for ch in chans:
                    if not re.fullmatch(r"[XYZxyz](position|rotation)", ch, re.I):
                        raise BvhError(f"{path}: unknown channel {ch!r} of joint {names[stack[-1]]}")
                channels[stack[-1]] = chans
                i += 2 + n
            else:
                raise BvhError(f"{path}: unexpected {t!r} in HIERARCHY")
    except (IndexError, ValueError) as exc:
        if isinstance(exc, BvhError):
            raise
        raise BvhError(f"{path}: malformed HIERARCHY ({exc})") from None
    if not names:
        raise BvhError(f"{path}: HIERARCHY has no joints")
    m = re.search(r"Frames:\s*(\d+)\s*Frame Time:\s*([0-9.eE+-]+)", motion_text)
    if m is None:
        raise BvhError(f"{path}: MOTION needs 'Frames: N' and 'Frame Time: T'")
    n_frames, frame_time = int(m.group(1)), float(m.group(2))
    n_channels = sum(len(c) for c in channels)
    try:
        values = np.array(motion_text[m.end() :].split(), dtype=np.float64)
    except ValueError:
        raise BvhError(f"{path}: MOTION holds something that is not a number") from None
    if n_frames == 0 or values.size < n_frames * n_channels:
        raise BvhError(
            f"{path}: MOTION has {values.size} values, {n_frames} frames x {n_channels} channels were announced"
        )
    motion = values[: n_frames * n_channels].reshape(n_frames, n_channels)
    if not np.all(np.isfinite(motion)):
        raise BvhError(f"{path}: MOTION contains NaN or infinite values")
    starts = np.cumsum([0] + [len(c) for c in channels[:-1]])
    return BvhClip(str(path), names, np.array(parents), np.array(offsets), channels, starts, motion, frame_time)


@dataclass
class ArmTrack:
    """Per frame, both arms in the clip's chest frame (unit directions)."""

    upper: np.ndarray  # (F, 2, 3) side (left, right): shoulder -> elbow
    fore: np.ndarray  # (F, 2, 3) elbow -> wrist
    chest: np.ndarray  # (F, 3, 3) rows: the chest frame's x, y, z in world coordinates


def _find(clip: BvhClip, side: str, role: str, joint_map: dict | None) -> int:
    if joint_map and (side, role) in joint_map:  # a name the user gave must exist: no silent fall-back
        try:
            return clip.index(joint_map[(side, role)])
        except KeyError:
            raise BvhError(
                f"{clip.path}: the joint map names {joint_map[(side, role)]!r} as the {side} {role}, but the file has "
                f"no such joint; its joints are {', '.join(clip.names)}"
            ) from None
    names = JOINT_NAMES[(side, role)]
    for n in names:
        try:
            return clip.index(n)
        except KeyError:
            continue
    raise BvhError(
        f"{clip.path}: no {side} {role} joint; looked for {names}. "
        f"For another skeleton name its joints: `armpose-gpu poses --joint-map MAP.json` with "
        f'{{"{side} {role}": "YourJointName"}} in MAP.json, '
        f"or joint_map={{('{side}', '{role}'): 'YourJointName'}} in Python."
    )


def arm_track(clip: BvhClip, *, joint_map: dict | None = None) -> ArmTrack:
    """Upper-arm and forearm directions relative to the chest, per frame."""
    idx = {(s, r): _find(clip, s, r, joint_map) for s in ("left", "right") for r in ("shoulder", "elbow", "wrist")}
    pos, _ = clip.world()
    root = pos[:, 0]
    ls, rs = pos[:, idx["left", "shoulder"]], pos[:, idx["right", "shoulder"]]
    x = _unit(ls - rs, clip, "the shoulders coincide")
    up = (ls + rs) / 2 - root
    y = _unit(up - np.sum(up * x, -1, keepdims=True) * x, clip, "the spine is parallel to the shoulders")
    z = np.cross(x, y)
    chest = np.stack([x, y, z], axis=1)  # (F, 3, 3): world -> chest is chest @ v
    upper = np.empty((clip.n_frames, 2, 3))
    fore = np.empty((clip.n_frames, 2, 3))
    for s, side in enumerate(("left", "right")):
        sh, el, wr = (pos[:, idx[side, r]] for r in ("shoulder", "elbow", "wrist"))
        upper[:, s] = np.einsum("fij,fj->fi", chest, _unit(el - sh, clip, f"the {side} upper arm has no length"))
        fore[:, s] = np.einsum("fij,fj->fi", chest, _unit(wr - el, clip, f"the {side} forearm has no length"))
    return ArmTrack(upper, fore, chest)


def _unit(v: np.ndarray, clip: BvhClip, what: str) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(n < 1e-9):
        raise BvhError(f"{clip.path}: {what} in some frames; cannot retarget")
    return v / n


def poses_from_directions(upper: np.ndarray, fore: np.ndarray) -> np.ndarray:
    """8-DOF pose rows (F, 10) from unit upper-arm and forearm directions (F, 2, 3)."""
    out = np.empty((len(upper), POSE_WIDTH))
    for s in range(2):
        out[:, SHOULDER[s]], out[:, ELBOW[s]] = arm_from_directions(upper[:, s], fore[:, s])
    return out


def retarget(clip: BvhClip, *, mirror: bool = False, joint_map: dict | None = None) -> np.ndarray:
    """The clip's frames as 8-DOF poses (F, 10); with ``mirror`` also their mirror images (2F, 10)."""
    track = arm_track(clip, joint_map=joint_map)
    poses = poses_from_directions(track.upper, track.fore)
    if mirror:
        poses = np.concatenate([poses, mirror_poses(poses)])
    return poses
