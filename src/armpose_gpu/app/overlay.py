"""Drawing what the matcher saw and found over a frame (for videos and the live page)."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

__all__ = ["draw_result", "draw_views", "view_result", "MAX_OVERLAY_WIDTH"]

_COLOURS = {"left": (60, 60, 255), "right": (60, 220, 60)}  # BGR: left arm red, right arm green
_LINKS = (("shoulder", "elbow"), ("elbow", "wrist"), ("wrist", "hand_tip"))


def draw_result(
    frame: np.ndarray,
    result,
    *,
    fps: float | None = None,
    truth2d: np.ndarray | None = None,
    segmentation=None,
    camera=None,
) -> np.ndarray:
    """A copy of ``frame`` with the fitted arms, their angles and the frame rate drawn on it.

    ``segmentation`` (the matcher's ``last_segmentation``), if given, outlines the
    extracted arm and face regions; ``truth2d`` (2, 4, 2) is drawn as thin white
    lines (synthetic runs). ``camera`` (the matcher's ``frame_camera``): with a lens,
    the regions, found in the undistorted frame, are drawn through it onto the
    frame as given.
    """
    lens = camera if camera is not None and camera.has_distortion else None
    img = frame.copy()
    scale = max(1, round(img.shape[1] / 640))
    if segmentation is not None:
        work_w = segmentation.skin.shape[1]
        k = img.shape[1] / work_w
        regions = [
            (a.region, _COLOURS["left" if a.side == 0 else "right"]) for a in segmentation.arms if a.region is not None
        ]
        if segmentation.face is not None:
            regions.append((segmentation.face, (220, 180, 120)))
        for region, colour in regions:
            approx = cv2.CHAIN_APPROX_NONE if lens is not None else cv2.CHAIN_APPROX_SIMPLE  # every point bends
            contours, _ = cv2.findContours(region.mask.astype(np.uint8), cv2.RETR_EXTERNAL, approx)
            for c in contours:
                pts = (c.reshape(-1, 2) + np.array(region.bbox[:2])) * k
                if lens is not None:
                    pts = lens.distort_points(pts)
                pts = np.round(pts).astype(np.int32)
                cv2.polylines(img, [pts], True, tuple(int(v * 0.6) for v in colour), scale, cv2.LINE_AA)
    if truth2d is not None:
        for s in range(2):
            for k in range(3):
                a, b = truth2d[s, k], truth2d[s, k + 1]
                cv2.line(img, tuple(int(v) for v in a), tuple(int(v) for v in b), (255, 255, 255), 1, cv2.LINE_AA)
    y = 20 * scale
    for arm in result.arms:
        colour = _COLOURS[arm.side]
        if arm.found:
            for a, b in _LINKS:
                pa = tuple(int(round(v)) for v in arm.joints2d[a])
                pb = tuple(int(round(v)) for v in arm.joints2d[b])
                cv2.line(img, pa, pb, colour, 3 * scale, cv2.LINE_AA)
            for name in ("shoulder", "elbow", "wrist"):
                cv2.circle(
                    img, tuple(int(round(v)) for v in arm.joints2d[name]), 4 * scale, (255, 255, 255), -1, cv2.LINE_AA
                )
            text = f"{arm.side}: elbow {np.degrees(arm.elbow_angle):5.1f} deg  eq2 {arm.score:.3f}"
        else:
            text = f"{arm.side}: {arm.status}"
        cv2.putText(img, text, (8 * scale, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5 * scale, colour, scale, cv2.LINE_AA)
        y += 20 * scale
    if fps is not None:
        cv2.putText(
            img,
            f"{fps:5.1f} fps",
            (8 * scale, y),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5 * scale,
            (255, 255, 255),
            scale,
            cv2.LINE_AA,
        )
    return img


#: the widest side-by-side overlay of several views: wider, the views are scaled down together (a 4K frame's width)
MAX_OVERLAY_WIDTH = 3840


def view_result(result, view: int):
    """``result`` as view ``view`` sees it: each arm's ``joints2d`` in that view's pixels
    (``joints2d_views[view]``) and its score there (``view_scores[view]``, the overall score where the view
    did not find the arm). View 0 of a one-camera result is ``result`` itself."""
    arms = []
    for arm in result.arms:
        if len(arm.joints2d_views) <= 1:
            return result
        score = (arm.view_scores or [None] * len(arm.joints2d_views))[view]
        arms.append(
            dataclasses.replace(arm, joints2d=arm.joints2d_views[view], score=arm.score if score is None else score)
        )
    return dataclasses.replace(result, left=arms[0], right=arms[1])


def draw_views(
    frames,
    result,
    *,
    fps: float | None = None,
    truth2d=None,
    segmentations=None,
    cameras=None,
    labels=None,
) -> np.ndarray:
    """The views of a multi-view ``result`` side by side in one image: view ``v`` is :func:`draw_result` of
    ``frames[v]`` with the arms in that view's pixels, ``segmentations[v]`` and ``cameras[v]`` (the matcher's
    ``views[v].last_segmentation`` and ``frame_cameras[v]``), ``truth2d[v]`` if given, and ``labels[v]``
    written in its bottom-left corner; the frame rate on view 0. Views of other heights are scaled to view
    0's height, and the whole scaled down to at most :data:`MAX_OVERLAY_WIDTH` pixels wide; the sizes are
    even (video encoders ask for it)."""
    n = len(frames)
    drawn = []
    for v in range(n):
        img = draw_result(
            frames[v],
            view_result(result, v),
            fps=fps if v == 0 else None,
            truth2d=None if truth2d is None else truth2d[v],
            segmentation=None if segmentations is None else segmentations[v],
            camera=None if cameras is None else cameras[v],
        )
        if labels is not None:
            scale = max(1, round(img.shape[1] / 640))
            cv2.putText(
                img,
                str(labels[v]),
                (8 * scale, img.shape[0] - 10 * scale),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.5 * scale,
                (255, 255, 255),
                scale,
                cv2.LINE_AA,
            )
        drawn.append(img)
    h = drawn[0].shape[0]
    drawn = [d if d.shape[0] == h else cv2.resize(d, (max(1, round(d.shape[1] * h / d.shape[0])), h)) for d in drawn]
    out = np.hstack(drawn)
    k = min(1.0, MAX_OVERLAY_WIDTH / out.shape[1])
    w2, h2 = int(out.shape[1] * k) // 2 * 2, int(out.shape[0] * k) // 2 * 2
    if (w2, h2) != (out.shape[1], out.shape[0]):
        out = cv2.resize(out, (w2, h2), interpolation=cv2.INTER_AREA)
    return out
