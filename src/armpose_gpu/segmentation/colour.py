"""The skin's colour against the clothes' (what replaces the paper's brightness threshold).

A pixel is skin when its colour is more likely under the subject's skin model
than under the model of the clothes the subject wears. Both are histograms
over one colour space, learnt from the frames themselves:

- **The colour space** is chroma and brightness in logarithms,
  ``u = log(R+4) - log(G+4)``, ``v = log(G+4) - log(B+4)`` and
  ``w = mean(log(C+4))``. A change of exposure moves only ``w``; a change of
  the light's colour (white balance, warm or cool light) moves ``u`` and
  ``v`` by one constant for every pixel, so skin and shirt stay as far apart
  as they were. Skin of every tone has red > green > blue: ``u`` and ``v`` are
  positive, from about 0.05 (very light, pinkish) to 0.5 (dark, saturated);
  grey and white shirts sit at 0, navy far below, red far to the right.
- **The skin model** starts as a generic prior: a broad Gaussian in
  ``(u, v)`` over every skin tone, flat in brightness. It adapts to the
  subject from the face (where the camera and the body model put it, the
  part below the hair) over the last frames (12 by default), and keeps a
  share of the prior, so arms in other light than the face still count.
- **The clothes model** is the histogram of the foreground where the body
  model puts the shirt (the torso, and below the waist for the trousers),
  over the same frames. Pixels the skin model calls skin are left out while
  they are a minority there (arms crossing the torso), so the model never
  learns the arms; a stripe or print gives it several modes.
- **A floor** under the clothes' density means a colour unlike both models
  is not skin.

How well the models tell the face's pixels from the clothes' over the window
is the scene's colour contrast: the *confusion*, the larger of the share of
the face called not skin and the share of the clothes called skin (0 when
they are apart; about 0.5 when a shirt has the skin's colour). Above
``low_contrast_confusion`` the segmentation says so
(:data:`~.config.Status.LOW_CONTRAST`) instead of reporting arms it cannot see.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["ColourModel", "colour_bins", "colour_features"]

_LOG = np.log(np.arange(256, dtype=np.float32) + 4.0)
U_BINS = V_BINS = 40
U_LO, U_STEP = -1.2, 0.06
W_BINS = 12
W_LO, W_STEP = float(np.log(4.0)), float((np.log(259.0) - np.log(4.0)) / 12)
N_BINS = W_BINS * U_BINS * V_BINS


def colour_features(bgr: np.ndarray) -> np.ndarray:
    """(N, 3) float32 ``(u, v, w)`` of (N, 3) uint8 BGR pixels (see the module docstring)."""
    lg = _LOG[bgr]
    out = np.empty((len(bgr), 3), np.float32)
    out[:, 0] = lg[:, 2] - lg[:, 1]
    out[:, 1] = lg[:, 1] - lg[:, 0]
    out[:, 2] = lg.mean(axis=1)
    return out


def _feature_bins(f: np.ndarray) -> np.ndarray:
    iu = np.clip(((f[:, 0] - U_LO) / U_STEP).astype(np.int32), 0, U_BINS - 1)
    iv = np.clip(((f[:, 1] - U_LO) / U_STEP).astype(np.int32), 0, V_BINS - 1)
    iw = np.clip(((f[:, 2] - W_LO) / W_STEP).astype(np.int32), 0, W_BINS - 1)
    return (iw * U_BINS + iu) * V_BINS + iv


_BIN_OF_COLOUR: np.ndarray | None = None  # (2**18,) int16: the bin of each BGR colour at 6 bits a channel


def _bin_table() -> np.ndarray:
    global _BIN_OF_COLOUR
    if _BIN_OF_COLOUR is None:
        q = np.arange(64, dtype=np.uint8) * 4 + 2  # the middle of each four grey levels
        b, g, r = np.meshgrid(q, q, q, indexing="ij")
        bgr = np.stack([b.ravel(), g.ravel(), r.ravel()], axis=1)
        _BIN_OF_COLOUR = _feature_bins(colour_features(bgr)).astype(np.int16)
    return _BIN_OF_COLOUR


def colour_bins(bgr: np.ndarray) -> np.ndarray:
    """(N,) histogram bin (w major, then u, then v) of (N, 3) uint8 BGR pixels.

    By a table of every colour at 6 bits a channel (built once, 512 kB, which
    stays in the cache): a lookup per pixel instead of three logarithms. A step
    of 4 grey levels moves a dark pixel's chroma by less than a bin.
    """
    c = bgr >> 2
    key = (c[:, 0].astype(np.int32) << 12) | (c[:, 1].astype(np.int32) << 6) | c[:, 2]
    return _bin_table()[key]


def _bin_centres() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    w = W_LO + (np.arange(W_BINS) + 0.5) * W_STEP
    u = U_LO + (np.arange(U_BINS) + 0.5) * U_STEP
    return np.meshgrid(w, u, u, indexing="ij")  # (W, U, V) each


def _smooth(hist: np.ndarray, sigma_uv: float, sigma_w: float) -> np.ndarray:
    """A (W, U, V) histogram blurred by Gaussians of ``sigma_uv`` bins in chroma and ``sigma_w`` in brightness."""
    h = hist.astype(np.float32)
    if sigma_uv > 0:
        # the brightness slices side by side, apart by enough zeros that none blurs into the next; the
        # kernel cut at 2 sigma (5 taps for 1 bin: half of OpenCV's own choice, and as good here)
        k = 2 * int(np.ceil(2 * sigma_uv)) + 1
        pad = k // 2
        tall = np.zeros((W_BINS, U_BINS + 2 * pad, V_BINS), np.float32)
        tall[:, pad:-pad] = h
        tall = cv2.GaussianBlur(tall.reshape(-1, V_BINS), (k, k), sigma_uv, borderType=cv2.BORDER_CONSTANT)
        h = tall.reshape(W_BINS, U_BINS + 2 * pad, V_BINS)[:, pad:-pad]
    if sigma_w > 0:
        k = 2 * int(np.ceil(2 * sigma_w)) + 1
        flat = np.ascontiguousarray(h).reshape(W_BINS, -1)
        h = cv2.GaussianBlur(flat, (1, k), sigmaX=0.01, sigmaY=sigma_w, borderType=cv2.BORDER_REPLICATE)
        h = h.reshape(W_BINS, U_BINS, V_BINS)
    return h


def _normalised(h: np.ndarray) -> np.ndarray:
    s = float(h.sum())
    return h / s if s > 0 else h


def skin_prior() -> np.ndarray:
    """The generic skin density over the bins: every tone from very light to very dark.

    A Gaussian in chroma, mean (u, v) = (0.28, 0.20), standard deviations 0.16
    and 0.13 with correlation 0.6 (darker skin is more saturated in both), flat
    in brightness above the darkest fifth of the range, where sensor noise
    makes chroma meaningless.
    """
    w, u, v = _bin_centres()
    mu, sd, rho = np.array([0.28, 0.20]), np.array([0.16, 0.13]), 0.6
    du, dv = (u - mu[0]) / sd[0], (v - mu[1]) / sd[1]
    q = (du * du - 2 * rho * du * dv + dv * dv) / (1 - rho * rho)
    p = np.exp(-0.5 * q) * np.clip((w - np.log(14.0)) / 0.5, 0, 1)
    return _normalised(p.astype(np.float32))


class ColourModel:
    """The skin and clothes colour models of one camera, learnt from the last ``frames`` frames.

    Each frame adds two histograms of counts, the face's and the clothes', chosen
    from that frame alone (and from the face model, for the arms crossing the torso);
    the models are the smoothed sums over the window, kept by integer counts, so they
    are exact: after ``memory`` = 2 ``frames`` - 1 frames they depend on nothing older.
    ``armpose-gpu batch`` relies on that: a chunk's warm-up rebuilds the models a run
    through the whole video would have. ``prior_share``: the share of the generic
    prior kept in the skin model; ``floor``: the density a colour unlike both models
    is given on the clothes' side (times the uniform density).
    """

    def __init__(self, *, frames: int = 12, prior_share: float = 0.2, floor: float = 0.5) -> None:
        if int(frames) < 1:
            raise ValueError(f"the colour models need a window of at least 1 frame, got {frames}")
        self.frames = int(frames)
        self.prior_share = float(prior_share)
        self.floor = float(floor) / N_BINS
        self.prior = skin_prior()
        self._prior_flat = self.prior.reshape(-1)
        self.reset()

    @property
    def memory(self) -> int:
        """How many past frames (this one included) the models depend on."""
        return 2 * self.frames - 1

    def reset(self) -> None:
        """Forget every frame."""
        # per frame of the window: the face's counts and the clothes' counts (without the arms)
        self._counts = np.zeros((2, self.frames, N_BINS), np.int32)
        self._sums = np.zeros((2, N_BINS), np.int64)
        self._slot = 0
        self.face: np.ndarray | None = None  # (W, U, V) normalised, smoothed
        self.clothes: np.ndarray | None = None
        self.confusion = 0.0
        self._lut = self._make_lut()

    @property
    def skin(self) -> np.ndarray:
        if self.face is None:
            return self.prior
        return self.prior_share * self.prior + (1 - self.prior_share) * self.face

    def _make_lut(self, skin: np.ndarray | None = None) -> np.ndarray:
        skin = self.skin if skin is None else skin
        clothes = self.clothes if self.clothes is not None else np.zeros_like(self.prior)
        return (np.log(skin + 1e-12) - np.log(clothes + self.floor)).reshape(-1)

    def log_ratio(self, bins: np.ndarray) -> np.ndarray:
        """log p(colour | skin) - log p(colour | clothes), per bin index of :func:`colour_bins`."""
        return self._lut[bins]

    @staticmethod
    def _density(counts: np.ndarray, sigma_uv: float, sigma_w: float) -> np.ndarray | None:
        if not counts.any():
            return None
        return _normalised(_smooth(counts.reshape(W_BINS, U_BINS, V_BINS), sigma_uv, sigma_w))

    def _push(self, which: int, counts: np.ndarray) -> None:
        old = self._counts[which, self._slot]
        self._sums[which] += counts - old
        self._counts[which, self._slot] = counts

    def update(self, face_bins: np.ndarray, clothes_bins: np.ndarray) -> None:
        """Learn from one frame: the bins of the foreground at the face and where the clothes are.

        The face: its pixels that the prior takes for skin, within 3 bins of
        chroma of their median (hair, eyes, a collar, a hand at the edge are a
        minority). The clothes: without what the skin model (with this face)
        calls skin, as long as that is a minority of the torso (arms in front
        of it); when it is most of the torso it is the shirt, and is learnt as
        such.
        """
        floor = self.floor
        raw = np.bincount(clothes_bins, minlength=N_BINS) if len(clothes_bins) >= 50 else None
        here = self._density(raw, 1.0, 0.0) if raw is not None else None  # this frame's clothes
        face = np.zeros(N_BINS, np.int32)
        if len(face_bins) >= 30:
            keep = face_bins[self._prior_flat[face_bins] > floor]
            if len(keep) >= 30:
                iu, iv = (keep // V_BINS) % U_BINS, keep % V_BINS
                keep = keep[(np.abs(iu - np.median(iu)) <= 3) & (np.abs(iv - np.median(iv)) <= 3)]
            if len(keep) >= 30:
                face = np.bincount(keep, minlength=N_BINS).astype(np.int32)
        self._push(0, face)
        self.face = self._density(self._sums[0], 1.0, 1.5)
        clothes = np.zeros(N_BINS, np.int32)
        skin = self.skin
        if raw is not None:
            skin_now = skin.reshape(-1)[clothes_bins] > here.reshape(-1)[clothes_bins] + floor
            if np.count_nonzero(skin_now) < 0.5 * len(clothes_bins):
                clothes = np.bincount(clothes_bins[~skin_now], minlength=N_BINS).astype(np.int32)
            else:
                clothes = raw.astype(np.int32)
        self._push(1, clothes)
        self._slot = (self._slot + 1) % self.frames
        self.clothes = self._density(self._sums[1], 1.0, 1.0)
        self._lut = self._make_lut(skin)
        # how well the models tell the window's faces from its clothes (exact counts)
        skin = self._lut > 0
        n_face, n_clothes = int(self._sums[0].sum()), int(self._sums[1].sum())
        self.confusion = (
            max(self._sums[0][~skin].sum() / n_face, self._sums[1][skin].sum() / n_clothes)
            if n_face > 0 and n_clothes > 0
            else 0.0
        )
