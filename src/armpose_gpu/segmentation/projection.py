"""Where the body is seen (paper 2.4: the camera and the body model say where the head and the shoulders
project): what the assignment and the split of merged regions measure the skin regions against."""

from __future__ import annotations

import cv2
import numpy as np

from ..camera.camera import Camera
from ..model.body import BodyModel
from ..templates.chain import ChainParams
from .config import SegmentationConfig
from .regions import Region, crop_region

__all__ = ["ProjectedBody"]


class ProjectedBody:
    """The body model, arms hanging, as one working-resolution camera sees it (working pixels).

    - ``head_px`` (2,), ``head_radius_px``: the head's centre and radius;
    - ``shoulder_px`` (2, 2): the shoulders, left then right;
    - ``reach_px`` (2,): how far from its shoulder an arm's skin may start
      (``reach_factor`` x the sleeve's end, plus the chain's dilation);
    - ``face_area_px``, ``arm_area_px``: the skin of the face and neck, and of
      a whole arm below the sleeve;
    - ``face_seen`` (H, W) bool: where the face and neck are seen (the model's face in a model image);
    - ``face_mask`` (H, W) bool: ``face_seen`` grown by the dilation radius plus 3 px;
    - ``face_core`` (H, W) bool: the face between the hair and the chin, where the skin's colour is learnt;
    - ``clothes_mask`` (H, W) bool: the inner part of the torso, and the hips below it, where the
      clothes' colour is learnt; ``person_core``: the two together, what the subject's foreground
      is connected to;
    - ``min_area``: the smallest region kept (``min_area_at_640`` at this width);
    - ``roi`` (x0, y0, x1, y1): the box the head and the arms can reach.
    """

    def __init__(self, camera: Camera, body: BodyModel, config: SegmentationConfig, params: ChainParams) -> None:
        self.camera = camera
        self.body = body
        self.params = params
        cam, b = camera, body
        K, _, _ = cam.decompose()
        self.focal_px = float(max(K[0, 0], K[1, 1]))
        head = np.array(b.head_centre)
        self.head_px = cam.project(head)
        self.head_radius_px = self.focal_px * max(b.head_width, b.head_height) / 2 / cam.depth(head)
        self.shoulder_px = np.stack([cam.project(b.shoulder_position(s)) for s in ("left", "right")])
        depth = np.array([cam.depth(b.shoulder_position(s)) for s in ("left", "right")])
        reach = b.sleeve_length + b.upper_arm_radius
        self.reach_px = config.reach_factor * self.focal_px * reach / depth + 2 * params.dilate_radius + 4
        # face + neck as seen: the head ellipse and the neck column
        a = self.focal_px * b.head_width / 2 / cam.depth(head)
        c = self.focal_px * b.head_height / 2 / cam.depth(head)
        neck = (self.focal_px / cam.depth(head)) ** 2 * (2 * b.neck_radius) * (b.neck_length + b.torso_top)
        self.face_area_px = np.pi * a * c + neck
        self.min_area = config.min_area_at_640 * (cam.image_size[0] / 640.0) ** 2
        # the skin of a whole arm as seen (below the sleeve: upper arm, forearm, hand side on)
        depth = float(np.mean([cam.depth(b.shoulder_position(s)) for s in ("left", "right")]))
        skin = (
            2 * b.upper_arm_radius * (b.upper_arm_length - b.sleeve_length)
            + 2 * b.forearm_radius * b.forearm_length
            + 2 * b.hand_radius * b.hand_length
        )
        self.arm_area_px = (self.focal_px / depth) ** 2 * skin
        face = self._face_labels()
        self.face_seen = face > 0
        g = self.params.dilate_radius + 3
        self.face_mask = cv2.dilate(face, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * g + 1, 2 * g + 1))) > 0
        # the face below the hair and above the chin (a collar may hide the neck)
        self.face_core = cv2.erode(face, np.ones((3, 3), np.uint8)) > 0
        self.face_core[: max(int(self.head_px[1] - 0.2 * self.head_radius_px), 0)] = False
        self.face_core[max(int(self.head_px[1] + 0.8 * self.head_radius_px), 0) :] = False
        self.clothes_mask = self._clothes_mask()
        self.person_core = self.face_core | self.clothes_mask
        self.roi = self._reach_roi()

    def _reach_roi(self) -> tuple[int, int, int, int]:
        """The image box (x0, y0, x1, y1) that the head and the arms can reach: nothing else is segmented.

        The hands reach at most ``arm_length`` (plus the hand's radius) from a
        shoulder; the sphere of that radius around each shoulder, and the head,
        are projected (sampled on their surface, with a margin of 1.3x the
        projected radius and the operator chain's margin).
        """
        b = self.body
        reach = b.arm_length + b.hand_radius
        u, v = np.meshgrid(np.linspace(0, np.pi, 13), np.linspace(0, 2 * np.pi, 25))
        sphere = np.stack([np.sin(u) * np.cos(v), np.cos(u), np.sin(u) * np.sin(v)], -1).reshape(-1, 3)
        pts = [np.array(b.shoulder_position(s)) + reach * 1.05 * sphere for s in ("left", "right")]
        pts.append(np.array(b.head_centre) + sphere * np.array([b.head_width, b.head_height, b.head_depth]))
        pts = np.concatenate(pts)
        iw, ih = self.camera.image_size
        depth = self.camera.depth(pts)
        if np.any(depth <= 0.05):  # the camera is inside the reach: segment everything
            return (0, 0, iw, ih)
        px = self.camera.project(pts)
        m = self.params.margin + 8
        x0, y0 = np.floor(px.min(axis=0)) - m
        x1, y1 = np.ceil(px.max(axis=0)) + m
        return (int(np.clip(x0, 0, iw)), int(np.clip(y0, 0, ih)), int(np.clip(x1, 0, iw)), int(np.clip(y1, 0, ih)))

    def _clothes_mask(self) -> np.ndarray:
        """The torso box shrunk to its inner part (where arms hanging do not cover it), with the hips
        below it: the convex hull of its projected corners."""
        from ..model.solids import static_solids

        solids = static_solids(self.body)
        lo, hi = solids.box_min.copy(), solids.box_max.copy()
        size = hi - lo
        lo[0], hi[0] = lo[0] + 0.2 * size[0], hi[0] - 0.2 * size[0]
        lo[1], hi[1] = lo[1] - 0.15, hi[1] - 0.12 * size[1]  # down to the hips, below the shoulders
        corners = np.array(np.meshgrid(*zip(lo, hi))).reshape(3, -1).T
        iw, ih = self.camera.image_size
        mask = np.zeros((ih, iw), np.uint8)
        if np.all(self.camera.depth(corners) > 0.05):
            hull = cv2.convexHull(np.rint(self.camera.project(corners)).astype(np.int32))
            cv2.fillConvexPoly(mask, hull, 1)
        return mask > 0

    def _face_labels(self) -> np.ndarray:
        """Where the model's head and neck are seen (the arms hanging), uint8 0/1."""
        from ..model.pose import Pose
        from ..model.solids import Label
        from ..reference.silhouette import render_labels

        iw, ih = self.camera.image_size
        r = int(np.ceil(1.6 * self.head_radius_px)) + 4
        x0, y0 = int(max(self.head_px[0] - r, 0)), int(max(self.head_px[1] - r, 0))
        x1 = int(min(self.head_px[0] + r, iw))
        neck = self.camera.project(self.body.neck_base)
        y1 = int(min(max(self.head_px[1] + r, neck[1] + 4), ih))
        mask = np.zeros((ih, iw), np.uint8)
        if x1 > x0 and y1 > y0:
            lab = render_labels(self.camera, self.body, Pose.rest(), size=(x1 - x0, y1 - y0), offsets=[(x0, y0)])[0]
            mask[y0:y1, x0:x1] = lab == Label.FACE
        return mask

    def outside_face(self, region: Region) -> np.ndarray:
        """The region's mask (its bbox) less where the model's face is seen."""
        x0, y0, x1, y1 = region.bbox
        return region.mask & ~self.face_mask[y0:y1, x0:x1]

    def without_face(self, region: Region) -> Region | None:
        """The part of a face-and-arm region outside the expected face, or None if too small."""
        keep = self.outside_face(region)
        if np.count_nonzero(keep) < self.min_area:
            return None
        return crop_region(keep, region.bbox)
