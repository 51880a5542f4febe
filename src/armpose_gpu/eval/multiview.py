"""The same pose rendered in every camera of a rig: per view its own frame, background, noise and 2D truth.

Any single-view renderer works that has ``camera``, ``background`` and
``render(pose)`` (whose frame has ``.frame`` and ``.labels``): the capsule
scene (:class:`~armpose_gpu.eval.scene.SceneRenderer`) and the independent
mesh renderer of the accuracy benchmark (tools/mesh_scene.py).

    from armpose_gpu.eval.rigs import rig
    from armpose_gpu.eval.multiview import MultiViewScene
    scene = MultiViewScene.capsules(rig("front+45").cameras, body, noise_sigma=2.0, seed=11)
    matcher.set_background(scene.backgrounds)
    mv = scene.render(pose)
    result = matcher.match_frame(mv.frames)
    mv.joints2d[1]                         # (2, 4, 2) the truth in view 1's pixels
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..camera.camera import Camera
from ..model.body import BodyModel
from ..model.pose import as_pose_array, forward_kinematics
from ..model.solids import Label
from .scene import SceneRenderer

__all__ = ["MultiViewFrame", "MultiViewScene", "view_seed", "MIN_VISIBLE_PX"]

#: an arm is "seen" by a view when at least this many of its pixels are visible (tools/bench_accuracy.py)
MIN_VISIBLE_PX = 30


def view_seed(seed: int, view: int) -> int:
    """The seed of view ``view``'s renderer: ``seed`` for view 0 (one camera renders as it always did),
    another per further view, so that every view has its own background and noise."""
    return int(seed) + 7919 * int(view)


@dataclass
class MultiViewFrame:
    """One pose seen by every view of a rig, with its truth."""

    pose: np.ndarray  # (10,)
    frames: list  # per view (H, W, 3) uint8 BGR
    backgrounds: list  # per view (H, W, 3) uint8 BGR: the frame without the subject
    joints3d: np.ndarray  # (2, 4, 3) world metres: side (left, right) x joint (shoulder, elbow, wrist, hand_tip)
    joints2d: list  # per view (2, 4, 2) pixels of that view
    labels: list  # per view (H, W) uint8 visible Label per pixel
    views: list  # per view the renderer's own frame (SceneFrame, MeshFrame, ...)

    def visible(self, view: int, min_px: int = MIN_VISIBLE_PX) -> tuple[bool, bool]:
        """Whether view ``view`` sees the left and the right arm (at least ``min_px`` visible pixels)."""
        lab = self.labels[view]
        return tuple(bool((lab == a).sum() >= min_px) for a in (Label.LEFT, Label.RIGHT))

    def visible_any(self, min_px: int = MIN_VISIBLE_PX) -> tuple[bool, bool]:
        """Whether any view sees the left and the right arm."""
        vis = [self.visible(v, min_px) for v in range(len(self.frames))]
        return tuple(any(v[s] for v in vis) for s in range(2))


class MultiViewScene:
    """One renderer per camera of a rig; :meth:`render` renders a pose in all of them."""

    def __init__(self, renderers: Sequence, body: BodyModel | None = None) -> None:
        renderers = list(renderers)
        if not renderers:
            raise ValueError("a multi-view scene needs at least one renderer")
        for r in renderers:
            if not all(hasattr(r, a) for a in ("camera", "background", "render")):
                raise ValueError(f"{type(r).__name__} is not a renderer (camera, background, render(pose))")
        self.renderers = renderers
        self.body = body or getattr(renderers[0], "body", None) or BodyModel()

    @classmethod
    def capsules(
        cls, cameras: Sequence[Camera], body: BodyModel | None = None, *, seed: int = 0, **options
    ) -> MultiViewScene:
        """The capsule scene in every camera; ``options`` as :class:`SceneRenderer`'s (noise_sigma,
        blobs, holes, ...), view ``v`` seeded with :func:`view_seed` (view 0 with ``seed`` itself)."""
        return cls.of(lambda cam, s: SceneRenderer(cam, body, seed=s, **options), cameras, seed=seed, body=body)

    @classmethod
    def of(
        cls, make: Callable[[Camera, int], object], cameras: Sequence[Camera], *, seed: int = 0, body=None
    ) -> MultiViewScene:
        """A renderer per camera made by ``make(camera, seed)``, view ``v`` with ``view_seed(seed, v)``."""
        if isinstance(cameras, Camera):
            cameras = [cameras]
        return cls([make(cam, view_seed(seed, v)) for v, cam in enumerate(cameras)], body)

    def __len__(self) -> int:
        return len(self.renderers)

    @property
    def cameras(self) -> list[Camera]:
        return [r.camera for r in self.renderers]

    @property
    def backgrounds(self) -> list[np.ndarray]:
        """Per view the frame without the subject (what ``Matcher.set_background`` takes)."""
        return [r.background for r in self.renderers]

    def render(self, pose) -> MultiViewFrame:
        """The subject in ``pose`` (a Pose or (10,) row) in every view."""
        p = as_pose_array(pose)
        if len(p) != 1:
            raise ValueError(f"render takes one pose, got {len(p)}")
        views = [r.render(p[0]) for r in self.renderers]
        # the truth of the rendered subject (its link lengths: the renderer's body)
        joints3d = forward_kinematics(self.body, p)[0]
        return MultiViewFrame(
            pose=p[0],
            frames=[fr.frame for fr in views],
            backgrounds=self.backgrounds,
            joints3d=joints3d,
            joints2d=[r.camera.project(joints3d, distort=True) for r in self.renderers],
            labels=[fr.labels for fr in views],
            views=views,
        )

    def render_sequence(self, poses):
        """Yield a :class:`MultiViewFrame` per pose of an (N, 10) pose array."""
        for row in as_pose_array(poses):
            yield self.render(row)
