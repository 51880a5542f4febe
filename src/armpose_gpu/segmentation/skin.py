"""The skin mask (paper 2.4): background subtraction, then a brightness threshold.

The user wears a black short-sleeved shirt, so the skin is what differs from
the background AND is bright: the foreground is where a channel's difference
to the background exceeds ``diff_threshold`` (default: from the background's
noise), the skin the foreground brighter than ``brightness_threshold``
(default: Otsu's threshold over the foreground's grey levels, which separates
the shirt from the skin); a 3x3 median against salt noise and a closing
against holes clean it up.
"""

from __future__ import annotations

import cv2
import numpy as np

from .background import BackgroundModel
from .config import SegmentationConfig

__all__ = ["diff_threshold", "otsu_threshold", "skin_mask"]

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


def skin_mask(
    frame: np.ndarray, background: BackgroundModel, config: SegmentationConfig, roi: tuple[int, int, int, int]
) -> tuple[np.ndarray, dict]:
    """Skin mask (uint8 0/1) of a frame and the thresholds used (``{"diff": ..., "brightness": ...}``).

    ``frame`` (H, W, 3) uint8 BGR of ``background``'s size. Only ``roi``
    (x0, y0, x1, y1; where the body can reach) is examined; the rest is 0.
    """
    x0, y0, x1, y1 = roi
    skin = np.zeros(frame.shape[:2], np.uint8)
    t_diff = diff_threshold(config, background.noise_sigma)
    if x1 <= x0 or y1 <= y0:
        return skin, {"diff": float(t_diff), "brightness": float(config.brightness_threshold or 0.0)}
    f = frame[y0:y1, x0:x1]
    d = cv2.absdiff(f, background.image[y0:y1, x0:x1])
    # any channel's difference above the threshold: threshold each channel to 255, then
    # their grey mix is nonzero exactly where one was (5x faster than a channel maximum)
    _, d3 = cv2.threshold(d, t_diff, 255, cv2.THRESH_BINARY)
    _, fg = cv2.threshold(cv2.cvtColor(d3, cv2.COLOR_BGR2GRAY), 0, 1, cv2.THRESH_BINARY)
    gray = cv2.cvtColor(f, cv2.COLOR_BGR2GRAY)
    t_b = float(config.brightness_threshold) if config.brightness_threshold is not None else otsu_threshold(gray, fg)
    _, bright = cv2.threshold(gray, t_b, 1, cv2.THRESH_BINARY)
    s = cv2.medianBlur(cv2.bitwise_and(fg, bright), 3)
    skin[y0:y1, x0:x1] = cv2.morphologyEx(s, cv2.MORPH_CLOSE, _CLOSE)
    return skin, {"diff": float(t_diff), "brightness": float(t_b)}
