"""PoseSet: N 8-DOF poses with their provenance (paper 2.2: 4796 poses from motion capture).

Built from motion-capture clips by farthest-point sampling in joint space:
each pose is described by the unit directions of both upper arms and both
forearms (12 numbers, what a model image depends on), poses outside the joint
limits are dropped, and sampling stops early when the farthest remaining pose
is closer than ``min_distance`` to the chosen ones (duplicates).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from ..model.body import BodyModel
from ..model.pose import JointLimits, as_pose_array, forward_kinematics

__all__ = ["PoseSet", "pose_features", "farthest_point_sampling", "DEFAULT_POSE_COUNT", "CMU_ACKNOWLEDGEMENT"]

DEFAULT_POSE_COUNT = 4796
CMU_ACKNOWLEDGEMENT = (
    "The data used in this project was obtained from mocap.cs.cmu.edu. "
    "The database was created with funding from NSF EIA-0196217."
)


def pose_features(poses) -> np.ndarray:
    """(N, 12) joint-space descriptors: unit upper-arm and forearm directions of both arms."""
    j = forward_kinematics(BodyModel(), as_pose_array(poses))
    u = j[:, :, 1] - j[:, :, 0]
    f = j[:, :, 2] - j[:, :, 1]
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    f /= np.linalg.norm(f, axis=-1, keepdims=True)
    return np.concatenate([u, f], axis=-1).reshape(len(j), 12)


def farthest_point_sampling(features: np.ndarray, n: int, *, min_distance: float = 0.0, seed: int = 0) -> np.ndarray:
    """Indices of up to ``n`` rows chosen greedily, each farthest from those before.

    Starts from a seeded random row; stops early when the farthest remaining
    row is within ``min_distance`` of a chosen one.
    """
    x = np.asarray(features, dtype=np.float64)
    m = len(x)
    if m == 0:
        return np.zeros(0, dtype=np.int64)
    n = min(int(n), m)
    rng = np.random.default_rng(seed)
    chosen = np.empty(n, dtype=np.int64)
    chosen[0] = rng.integers(m)
    dist = np.linalg.norm(x - x[chosen[0]], axis=1)
    k = 1
    while k < n:
        nxt = int(np.argmax(dist))
        if dist[nxt] <= min_distance:
            break
        chosen[k] = nxt
        dist = np.minimum(dist, np.linalg.norm(x - x[nxt], axis=1))
        k += 1
    return chosen[:k]


@dataclass
class PoseSet:
    """N poses (N, 10) and where they came from."""

    poses: np.ndarray
    provenance: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.poses = as_pose_array(self.poses)
        if len(self.poses) == 0:
            raise ValueError("a PoseSet needs at least one pose")

    def __len__(self) -> int:
        return len(self.poses)

    @property
    def digest(self) -> str:
        """A hash of the poses (part of the template library's cache key)."""
        return hashlib.sha256(np.ascontiguousarray(self.poses, dtype="<f8").tobytes()).hexdigest()[:16]

    @classmethod
    def from_clips(
        cls,
        paths,
        *,
        n: int = DEFAULT_POSE_COUNT,
        mirror: bool = True,
        limits: JointLimits | None = None,
        min_distance: float = 1e-3,
        seed: int = 0,
        joint_map: dict | None = None,
    ) -> PoseSet:
        """Retarget BVH clips and farthest-point sample ``n`` poses from all their frames."""
        from .mocap import clip_name, read_bvh, read_bvh_text, retarget

        paths = [Path(p) for p in paths]
        if not paths:
            raise ValueError("give at least one BVH clip")
        limits = limits or JointLimits()
        rows, sources, clips = [], [], []
        for ci, p in enumerate(paths):
            clip = read_bvh(p)
            poses = retarget(clip, mirror=mirror, joint_map=joint_map)
            frames = np.arange(len(poses)) % clip.n_frames
            mirrored = np.arange(len(poses)) >= clip.n_frames
            keep = limits.contains(poses)
            rows.append(poses[keep])
            sources.append(np.stack([np.full(keep.sum(), ci), frames[keep], mirrored[keep]], axis=1))
            clips.append(
                {
                    "file": clip_name(p),
                    # of the clip's text, so a compressed copy (.bvh.gz) records the same clip
                    "sha256": hashlib.sha256(read_bvh_text(p).encode()).hexdigest(),
                    "frames": clip.n_frames,
                    "frame_time": clip.frame_time,
                    "kept": int(keep.sum()),
                    "dropped_outside_limits": int((~keep).sum()),
                }
            )
        allp = np.concatenate(rows)
        src = np.concatenate(sources)
        idx = farthest_point_sampling(pose_features(allp), n, min_distance=min_distance, seed=seed)
        provenance = {
            "method": (
                "retargeted BVH frames, joint limits applied, "
                "farthest-point sampling of upper-arm and forearm directions"
            ),
            "clips": clips,
            "candidates": int(len(allp)),
            "requested": int(n),
            "count": int(len(idx)),
            "mirror": bool(mirror),
            "min_distance": float(min_distance),
            "seed": int(seed),
            "sources": src[idx].tolist(),  # (clip index, frame, mirrored) per pose
        }
        return cls(allp[idx], provenance)

    # -- files -------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        path = Path(path)
        with open(path, "wb") as f:
            np.savez_compressed(
                f, poses=self.poses.astype(np.float32), provenance=np.array(json.dumps(self.provenance))
            )

    @classmethod
    def load(cls, path: str | Path) -> PoseSet:
        path = Path(path)
        if path.is_file() and path.open("rb").read(4) != b"PK\x03\x04":  # .npz files are zip archives
            raise ValueError(
                f"{path} is not a pose set: a pose set is an .npz file made by `armpose-gpu poses CLIP... -o poses.npz`"
            )
        try:
            with np.load(path, allow_pickle=False) as z:
                poses = z["poses"].astype(np.float64)
                provenance = json.loads(str(z["provenance"])) if "provenance" in z else {}
        except FileNotFoundError:
            raise ValueError(
                f"pose set {path} does not exist; make one with `armpose-gpu poses CLIP... -o {path}`"
            ) from None
        except (OSError, ValueError, KeyError, json.JSONDecodeError) as exc:
            raise ValueError(f"{path} is not a pose set (.npz with 'poses' of shape (N, 10)): {exc}") from None
        try:
            ps = cls(poses, provenance)
            ps.check_limits()
        except ValueError as exc:
            raise ValueError(f"pose set {path}: {exc}") from None
        return ps

    def check_limits(self, limits: JointLimits | None = None) -> None:
        """Raise ``ValueError`` naming the first pose outside the joint limits (an elbow, a shoulder's twist)."""
        limits = limits or JointLimits()
        bad = np.flatnonzero(~limits.contains(self.poses))
        if len(bad):
            i = int(bad[0])
            elbows = np.degrees(self.poses[i, 8:10])
            raise ValueError(
                f"{len(bad)} of {len(self)} poses are outside the joint limits, the first is pose {i} "
                f"(elbows {elbows[0]:.0f} and {elbows[1]:.0f} degrees; allowed "
                f"{np.degrees(limits.elbow_min):.0f} to {np.degrees(limits.elbow_max):.0f}, and a shoulder "
                f"twist within +-{np.degrees(limits.twist_max):.0f}); rebuild it with `armpose-gpu poses`"
            )

    @classmethod
    def default(cls) -> PoseSet:
        """The pose set shipped with the package (CMU motion capture; see its provenance)."""
        ref = resources.files("armpose_gpu").joinpath("data/poses_default.npz")
        with resources.as_file(ref) as p:
            return cls.load(p)
