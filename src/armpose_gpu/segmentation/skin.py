"""The skin mask (paper 2.4): background subtraction, then skin against clothes.

The foreground is where a channel of the frame lies more than
``diff_threshold`` (default: from the background's noise) outside the range
of the background within ``shake_px`` pixels (a camera that shook by a pixel
still matches), after a gain and offset per channel fitted to the frame
(:func:`~.background.fit_exposure`: a change of exposure or white balance).
Foreground not connected to the subject's torso and face, and farther than
``person_gap_at_640`` from them, is an object that moved and is dropped.

The skin is the foreground that looks like skin: with ``skin_model="colour"``
(the default) more like the subject's skin than like the clothes
(:mod:`.colour`, models learnt from the face and the torso as the frames come);
with ``"brightness"`` (the paper's, for a black shirt) brighter than
``brightness_threshold`` (default: Otsu's threshold over the foreground's grey
levels). A 3x3 median against salt noise and a closing against holes clean it
up.
"""

from __future__ import annotations

import cv2
import numpy as np

from .background import BackgroundModel, fit_exposure
from .colour import ColourModel, colour_bins
from .config import SegmentationConfig

__all__ = ["SkinModel", "diff_threshold", "otsu_threshold"]

_CLOSE = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))


def diff_threshold(config: SegmentationConfig, noise_sigma: float) -> float:
    """The foreground threshold in grey levels: configured, or ``noise_factor`` sigmas (at least ``min_diff``)."""
    if config.diff_threshold is not None:
        return config.diff_threshold
    return max(config.min_diff, config.noise_factor * noise_sigma)


def otsu_threshold(gray: np.ndarray, mask: np.ndarray) -> float:
    """Otsu's threshold of the grey levels under ``mask`` (shirt vs skin), clamped to 40..200; 60 under 16 pixels."""
    hist = cv2.calcHist([gray], [0], mask, [256], [0, 256]).ravel().astype(np.float64)
    total = hist.sum()
    if total < 16:
        return 60.0
    levels = np.arange(256)
    w0 = np.cumsum(hist)
    m0 = np.cumsum(hist * levels)
    w1 = total - w0
    mean0 = np.divide(m0, w0, out=np.zeros(256), where=w0 > 0)
    mean1 = np.divide(m0[-1] - m0, w1, out=np.zeros(256), where=w1 > 0)
    between = w0 * w1 * (mean0 - mean1) ** 2
    return float(np.clip(np.argmax(between), 40, 200))


def _any_channel_above(d: np.ndarray, t: float) -> np.ndarray:
    """uint8 0/1: where any channel of ``d`` (h, w, 3) uint8 exceeds ``t``."""
    # threshold each channel to 255, then their grey mix is nonzero exactly where one was (5x
    # faster than a channel maximum)
    _, d3 = cv2.threshold(d, t, 255, cv2.THRESH_BINARY)
    _, fg = cv2.threshold(cv2.cvtColor(d3, cv2.COLOR_BGR2GRAY), 0, 1, cv2.THRESH_BINARY)
    return fg


_BLOCK = np.ones((4, 4), np.uint8)


def _quarter(m: np.ndarray) -> np.ndarray:
    """uint8 0/1 at a quarter of the resolution: 1 where any pixel of the 4x4 block is (the block's
    maximum by a dilation toward its corner, then every 4th pixel; a partial last block left out)."""
    h, w = m.shape
    if h < 4 or w < 4:
        return np.zeros((h // 4, w // 4), np.uint8)
    return cv2.resize(cv2.dilate(m, _BLOCK, anchor=(0, 0)), (w // 4, h // 4), interpolation=cv2.INTER_NEAREST)


class SkinModel:
    """The skin mask of one camera's frames (module docstring): the background subtraction that
    holds up against exposure, shake and moved objects, and the colour models it learns.

    ``projected`` (:class:`~.projection.ProjectedBody`) says where the face, the clothes and the
    reach of the arms are in the working image.
    """

    def __init__(self, config: SegmentationConfig, projected) -> None:
        self.config = config
        self.projected = projected
        self.colour = ColourModel(
            frames=config.colour_frames, prior_share=config.colour_prior_share, floor=config.colour_floor
        )
        w = projected.camera.image_size[0]
        g = max(int(round(config.person_gap_at_640 * w / 640.0 / 4)), 1)  # at a quarter of the resolution
        self._gap = np.ones((2 * g + 1, 2 * g + 1), np.uint8)  # a square: separable, 10x faster than a disk
        x0, y0, x1, y1 = projected.roi
        core = _quarter(np.ascontiguousarray(projected.person_core[y0:y1, x0:x1]).view(np.uint8))
        self._core_idx = np.flatnonzero(core)  # flat indices in the quarter-resolution roi
        # where the colours are learnt, in the roi: 1 the face, 2 the clothes
        self._zone = np.zeros((y1 - y0, x1 - x0), np.uint8)
        self._zone[projected.clothes_mask[y0:y1, x0:x1]] = 2
        self._zone[projected.face_core[y0:y1, x0:x1]] = 1

    def reset(self) -> None:
        """Forget the learnt colours (a new subject, or a new background)."""
        self.colour.reset()

    def _difference(self, frame: np.ndarray, background: BackgroundModel) -> tuple[np.ndarray, float, dict]:
        """Per channel, how far the roi of ``frame`` lies outside the background's local range (uint8,
        after the exposure fit), the foreground threshold, and what was measured."""
        cfg = self.config
        x0, y0, x1, y1 = self.projected.roi
        t_diff = diff_threshold(cfg, background.noise_sigma)
        lo, hi = background.local_range(int(cfg.shake_px))
        lo, hi = lo[y0:y1, x0:x1], hi[y0:y1, x0:x1]
        info = {"diff": float(t_diff)}
        f = frame[y0:y1, x0:x1]
        if cfg.normalise_exposure:
            gain, offset = fit_exposure(frame, background.image)
            info["gain"] = [float(v) for v in gain]
            info["offset"] = [float(v) for v in offset]
            # applied where it moves some grey level of the background by more than 2 (else noise in the
            # fit): the frame mapped back to the background's exposure (one transform, not two of the range)
            top = float(background.top)
            if max(np.abs(offset).max(), np.abs((gain - 1) * top + offset).max()) > 2.0:
                inv = np.concatenate([np.diag(1 / gain), (-offset / gain)[:, None]], axis=1).astype(np.float32)
                f = cv2.transform(f, inv)
        return cv2.add(cv2.subtract(f, hi), cv2.subtract(lo, f)), t_diff, info  # 0 inside the range

    def _foreground_of(self, d: np.ndarray, t_diff: float) -> np.ndarray:
        fg = _any_channel_above(d, t_diff)
        return self._connected_to_person(fg) if self.config.person_gap_at_640 > 0 else fg

    def foreground(self, frame: np.ndarray, background: BackgroundModel) -> tuple[np.ndarray, dict]:
        """uint8 0/1 foreground of the roi (h, w of the roi), and what was measured."""
        d, t_diff, info = self._difference(frame, background)
        return self._foreground_of(d, t_diff), info

    def _connected_to_person(self, fg: np.ndarray) -> np.ndarray:
        """The foreground less what lies apart from the subject (a moved object): components that
        neither touch the torso or the face nor come within the gap of what does are dropped.

        Found at a quarter of the resolution (a 4x4 block is foreground when any of its pixels is,
        so nothing splits), 16x cheaper. Specks of one block are left to the median filter that
        follows: noise makes many, and judging each would cost more than the rest of the step."""
        small = _quarter(fg)
        n, lab = cv2.connectedComponents(small, connectivity=8)  # (with stats: 4x slower)
        if n <= 2:
            return fg
        ids = np.unique(lab.reshape(-1)[self._core_idx])
        ids = ids[ids > 0]
        area = np.bincount(lab.reshape(-1), minlength=n)
        others = np.setdiff1d(np.flatnonzero(area >= 2), np.concatenate([[0], ids]))
        if len(ids) == 0 or len(others) == 0:  # no subject to connect to, or nothing apart from it
            return fg
        g = self._gap.shape[0] // 2
        sh, sw = small.shape
        out = fg
        for k in others:
            ys, xs = np.nonzero(lab == k)
            x, y, cw, ch = int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1), int(ys.max() - ys.min() + 1)
            x0, y0, x1, y1 = max(x - g, 0), max(y - g, 0), min(x + cw + g, sw), min(y + ch + g, sh)
            crop = lab[y0:y1, x0:x1]
            subject = np.isin(crop, ids).view(np.uint8)
            if (cv2.dilate(subject, self._gap) & (crop == k)).any():
                continue  # within the gap of the subject
            if out is fg:
                out = fg.copy()
            own = np.repeat(np.repeat(lab[y : y + ch, x : x + cw] == k, 4, axis=0), 4, axis=1)
            out[4 * y : 4 * (y + ch), 4 * x : 4 * (x + cw)][own] = 0
        return out

    def mask(self, frame: np.ndarray, background: BackgroundModel) -> tuple[np.ndarray, dict]:
        """Skin mask (uint8 0/1, the frame's size; 0 outside the roi) and what was measured:
        ``diff``, ``gain``/``offset`` (exposure), and for the colour model ``colour_confusion`` and
        ``low_contrast``; for the brightness model ``brightness``."""
        x0, y0, x1, y1 = self.projected.roi
        skin = np.zeros(frame.shape[:2], np.uint8)
        if x1 <= x0 or y1 <= y0:
            return skin, {"diff": float(diff_threshold(self.config, background.noise_sigma)), "low_contrast": False}
        d, t_diff, info = self._difference(frame, background)
        fg = self._foreground_of(d, t_diff)
        f = frame[y0:y1, x0:x1]
        if self.config.skin_model == "brightness":
            gray = cv2.cvtColor(f, cv2.COLOR_BGR2GRAY)
            t_b = self.config.brightness_threshold
            t_b = float(t_b) if t_b is not None else otsu_threshold(gray, fg)
            _, s = cv2.threshold(gray, t_b, 1, cv2.THRESH_BINARY)
            s = cv2.bitwise_and(fg, s)
            info.update(brightness=t_b, low_contrast=False)
        else:
            s = np.zeros(fg.shape, np.uint8)
            bx, by, bw, bh = cv2.boundingRect(fg)  # only where there is foreground
            if bw > 0 and bh > 0:
                box = (slice(by, by + bh), slice(bx, bx + bw))
                pixels = np.ascontiguousarray(f[box]).reshape(-1, 3)
                sub = self._colour_skin(pixels, fg[box], box)
                sub |= self._faint_skin(pixels, fg[box], d[box], t_diff, background.image[y0:y1, x0:x1][box])
                s[box] = sub
            confusion = float(self.colour.confusion)
            info.update(colour_confusion=confusion, low_contrast=confusion > self.config.low_contrast_confusion)
        s = cv2.medianBlur(s, 3)
        skin[y0:y1, x0:x1] = cv2.morphologyEx(s, cv2.MORPH_CLOSE, _CLOSE)
        return skin, info

    def _colour_skin(self, pixels: np.ndarray, fg: np.ndarray, box) -> np.ndarray:
        """uint8 0/1 skin of the foreground ``fg`` of the roi's ``box`` (its ``pixels`` (h*w, 3) BGR) by the
        colour models, learnt from this frame first."""
        idx = np.flatnonzero(fg)
        bins = colour_bins(np.take(pixels, idx, axis=0))  # rows by take: 2.7x faster than pixels[idx]
        zone = np.ascontiguousarray(self._zone[box]).reshape(-1)[idx]
        self.colour.update(bins[zone == 1], bins[zone == 2])
        sub = np.zeros(fg.size, np.uint8)
        sub[idx] = self.colour.log_ratio(bins) > 0
        return sub.reshape(fg.shape)

    def _faint_skin(
        self, pixels: np.ndarray, fg: np.ndarray, d: np.ndarray, t_diff: float, bg: np.ndarray
    ) -> np.ndarray:
        """uint8 0/1 skin that differs from the background by less than the threshold (dark skin before a
        dark wall) but has turned a colour the skin model claims from one it does not: within the
        subject's box (``pixels``, ``fg``, the difference ``d`` and the background ``bg`` of it), more than
        half the threshold off the background, the frame's colour skin by a likelihood ratio above e
        (log 1) and e^3 more than the background's colour there."""
        out = np.zeros(fg.shape, np.uint8)
        if self.colour.face is None:
            return out
        idx = np.flatnonzero(_any_channel_above(d, 0.5 * t_diff) > fg)
        if len(idx) == 0:
            return out
        now = self.colour.log_ratio(colour_bins(np.take(pixels, idx, axis=0)))
        was = self.colour.log_ratio(colour_bins(np.take(np.ascontiguousarray(bg).reshape(-1, 3), idx, axis=0)))
        out.reshape(-1)[idx] = (now > 1.0) & (now - was > 3.0)
        return out
