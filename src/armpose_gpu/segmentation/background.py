"""The background model: the scene without the subject (paper 2.4's background subtraction)."""

from __future__ import annotations

import cv2
import numpy as np

from .._checks import check_image

__all__ = ["BackgroundModel", "estimate_noise_sigma", "fit_exposure"]


def estimate_noise_sigma(gray: np.ndarray) -> float:
    """Sensor noise sigma of one grey image (Immerkaer 1996: a Laplacian-difference mask)."""
    g = np.asarray(gray, dtype=np.float64)
    if g.shape[0] < 3 or g.shape[1] < 3:
        return 0.0
    k = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], dtype=np.float64)
    conv = cv2.filter2D(g, -1, k, borderType=cv2.BORDER_REFLECT)[1:-1, 1:-1]
    h, w = conv.shape
    return float(np.sqrt(np.pi / 2) * np.abs(conv).sum() / (6.0 * w * h))


def fit_exposure(frame: np.ndarray, background: np.ndarray, step: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel gain and offset that map ``background`` onto ``frame`` (both (H, W, 3) uint8): what a
    change of exposure or white balance between the background capture and the frame did.

    Over a grid of every ``step``-th pixel: from the median difference, a line
    per channel fitted twice on the pixels within 2.5 robust sigmas of the last
    fit, so the subject (a minority of the frame) does not pull it. The line is
    a total least-squares fit, since the frame and the background are equally
    noisy (least squares would bias the gain toward 0 by var / (var + sigma^2)).
    """
    y = np.ascontiguousarray(frame[::step, ::step].reshape(-1, 3).T, dtype=np.float32)  # (3, n)
    x = np.ascontiguousarray(background[::step, ::step].reshape(-1, 3).T, dtype=np.float32)
    xx, yy, xy = x * x, y * y, x * y
    # the start: an offset only (the median difference), which the subject cannot pull far
    gain, offset = np.ones(3, np.float32), np.median(y - x, axis=1).astype(np.float32)
    r = np.abs(y - (x + offset[:, None])).max(axis=0)
    w = (r < 2.5 * (float(np.median(r)) * 1.4826 + 1.0)).astype(np.float32)
    for _ in range(2):
        n = float(w.sum())
        if n < 16:
            break
        mx, my = (x @ w) / n, (y @ w) / n
        sxx = (xx @ w) / n - mx * mx
        syy = (yy @ w) / n - my * my
        sxy = (xy @ w) / n - mx * my
        # total least squares (Deming with equal noise in both images, as one camera gives): unlike
        # least squares, not biased toward 0 by the background's own noise
        dev = syy - sxx
        tls = (dev + np.sqrt(dev * dev + 4 * sxy * sxy)) / (2 * np.where(np.abs(sxy) > 1e-6, sxy, 1.0))
        # a flat channel (var < 1 grey level^2) says nothing of a gain: an offset only
        ok = (sxx >= 1.0) & (np.abs(sxy) > 1e-6)
        gain = np.where(ok, tls, 1.0).astype(np.float32)
        offset = (my - gain * mx).astype(np.float32)
        r = np.abs(y - (gain[:, None] * x + offset[:, None])).max(axis=0)
        w = (r < 2.5 * (float(np.median(r)) * 1.4826 + 1.0)).astype(np.float32)
    return gain, offset


class BackgroundModel:
    """The scene without the subject: one frame or the median of several.

    ``adapt_rate`` > 0 lets the model follow slow lighting drift while the
    subject is present: only pixels outside the (dilated) foreground are
    blended in, so the subject is never learned into the background.
    """

    def __init__(self, frames, *, adapt_rate: float = 0.0) -> None:
        if frames is None:
            raise ValueError(
                "the background is None: give an image of the scene without the subject, "
                "(H, W, 3) uint8 BGR as cv2.imread reads it (was the file read?)"
            )
        if isinstance(frames, np.ndarray) and frames.ndim == 3:
            frames = [frames]
        try:
            frames = list(frames)
        except TypeError:
            raise ValueError(
                f"the background must be an (H, W, 3) uint8 BGR image or a list of them, got {type(frames).__name__}"
            ) from None
        if not frames:
            raise ValueError("the background needs at least one frame without the subject")
        first = check_image(frames[0], "background")
        for i, f in enumerate(frames[1:], 1):
            check_image(f, f"background frame {i}", size=(first.shape[1], first.shape[0]))
        stack = np.stack(frames)
        self.image = np.median(stack, axis=0).astype(np.uint8) if len(frames) > 1 else first.copy()
        if len(frames) > 2:
            self.noise_sigma = float(np.median(stack.astype(np.float32).std(axis=0)))
        else:
            self.noise_sigma = estimate_noise_sigma(cv2.cvtColor(first, cv2.COLOR_BGR2GRAY))
        if not (0.0 <= adapt_rate <= 1.0):
            raise ValueError(f"adapt_rate must be in [0, 1], got {adapt_rate}")
        self.adapt_rate = float(adapt_rate)
        self._float = self.image.astype(np.float32)
        self._derived: dict = {}  # what is computed from the image once: its local ranges, its brightest value

    @property
    def size(self) -> tuple[int, int]:
        return (self.image.shape[1], self.image.shape[0])

    def resized(self, size: tuple[int, int]) -> BackgroundModel:
        if size == self.size:
            return self
        out = self._with(cv2.resize(self.image, size, interpolation=cv2.INTER_AREA))
        scale = np.sqrt((self.size[0] * self.size[1]) / (size[0] * size[1]))
        out.noise_sigma = self.noise_sigma / max(scale, 1.0)
        return out

    def _with(self, image: np.ndarray, blend: np.ndarray | None = None) -> BackgroundModel:
        """This model's noise and rate with ``image`` (its blend state ``blend``, else the image's own)."""
        out = BackgroundModel.__new__(BackgroundModel)
        out.__dict__.update(self.__dict__)
        out.image = image
        out._float = image.astype(np.float32) if blend is None else blend
        out._derived = {}
        return out

    def copy(self) -> BackgroundModel:
        """An independent model: the same image, noise and rate, its own blend state (what
        :meth:`update` changes)."""
        return self._with(self.image.copy(), self._float.copy())

    def undistorted(self, lens) -> BackgroundModel:
        """The model of the ideal camera: its image undistorted by the remap table of ``lens``
        (a :class:`~armpose_gpu.camera.camera.Camera` with distortion); the noise and rate kept."""
        return self._with(lens.undistort_image(self.image))

    @property
    def top(self) -> int:
        """The brightest value of the background (what an exposure change moves most)."""
        if "top" not in self._derived:
            self._derived["top"] = int(self.image.max())
        return self._derived["top"]

    def local_range(self, radius: int) -> tuple[np.ndarray, np.ndarray]:
        """Per channel, the least and the greatest value within ``radius`` pixels (a square) of each pixel.

        A pixel of a frame that lies inside its background's local range could be
        the background seen 1-2 px off (the camera shook); only one outside it is
        foreground.
        """
        if radius not in self._derived:
            if radius <= 0:
                self._derived[radius] = (self.image, self.image)
            else:
                k = np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)
                self._derived[radius] = (cv2.erode(self.image, k), cv2.dilate(self.image, k))
        return self._derived[radius]

    def update(self, frame: np.ndarray, foreground: np.ndarray) -> None:
        """Blend ``frame`` in where ``foreground`` (bool) is False, at ``adapt_rate``."""
        if self.adapt_rate <= 0:
            return
        keep = cv2.dilate(foreground.astype(np.uint8), np.ones((15, 15), np.uint8)) == 0
        blend = cv2.addWeighted(self._float, 1 - self.adapt_rate, frame.astype(np.float32), self.adapt_rate, 0)
        self._float[keep] = blend[keep]
        self.image = np.clip(np.rint(self._float), 0, 255).astype(np.uint8)
        self._derived = {}
