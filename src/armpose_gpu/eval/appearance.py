"""How the subject and the scene look: shirts, skin tones, light, and what changes between the
background capture and the frames (exposure, a 1 px shake, a moved object).

The paper's scene is a black short-sleeved shirt, bright skin and a static
background. Users wear what they wear, have any skin tone and film in rooms
whose light and contents change. :data:`APPEARANCES` names one variant per
case; both renderers (the package's :class:`~armpose_gpu.eval.scene.SceneRenderer`
and the independent ``tools/mesh_scene.py``) take an :class:`Appearance`, so the
tests and ``tools/bench_appearance.py`` run every variant on both bodies.

Colours are BGR, as OpenCV reads them. The skin tones span light to very dark
skin; the shirts are the usual ones plus a striped one, whose stripes follow
the world height.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

__all__ = ["APPEARANCES", "LOW_CONTRAST", "SHIRTS", "SKIN_TONES", "Appearance", "appearance"]

SKIN_TONES = {  # BGR albedo; sRGB (241,210,190) ... (80,55,42)
    "very_light": (190, 210, 241),
    "light": (145, 178, 224),
    "medium": (100, 135, 190),
    "dark": (62, 88, 135),
    "very_dark": (42, 55, 80),
}

SHIRTS = {  # BGR albedo
    "black": (22, 22, 26),
    "white": (225, 225, 228),
    "light_grey": (165, 165, 160),
    "navy": (90, 45, 30),
    "red": (40, 40, 175),
}


@dataclass(frozen=True)
class Appearance:
    """One look of the subject and the scene (``None``: the renderer's own choice)."""

    name: str = "paper"
    skin_bgr: tuple | None = None
    shirt_bgr: tuple | None = None
    stripe_bgr: tuple | None = None  # a second shirt colour in horizontal stripes
    stripe_period: float = 0.05  # metres of world height per stripe pair
    light_bgr: tuple = (1.0, 1.0, 1.0)  # the light's colour: scales the whole scene, background included
    light_dir: tuple | None = None
    exposure: float = 1.0  # gain of the frames against the captured background
    shake_px: int = 0  # each frame's background shifted by up to this many pixels
    moved_object: bool = False  # a box in the frames that the background capture does not hold
    background_gain: float = 1.0  # the room's brightness (1: the renderers' walls, darker than skin)

    def shirt_colour(self, shirt_bgr, height: np.ndarray) -> np.ndarray:
        """(N, 3) shirt albedo at world heights ``height`` (N,): one colour or stripes."""
        base = np.asarray(self.shirt_bgr if self.shirt_bgr is not None else shirt_bgr, float)
        out = np.broadcast_to(base, (len(height), 3)).copy()
        if self.stripe_bgr is not None:
            odd = np.floor(np.asarray(height) / (self.stripe_period / 2)).astype(int) % 2 == 1
            out[odd] = np.asarray(self.stripe_bgr, float)
        return out

    def lit_background(self, clean: np.ndarray) -> np.ndarray:
        """The scene without the subject under this light (float)."""
        return np.clip(clean * self.background_gain, 0, 255) * np.asarray(self.light_bgr, float)

    def frame_background(self, lit: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The background behind one frame: shaken, with the moved object (float, a copy)."""
        img = lit.copy()
        h, w = img.shape[:2]
        if self.shake_px > 0:
            dx, dy = (int(v) for v in rng.integers(-self.shake_px, self.shake_px + 1, 2))
            if dx == 0 and dy == 0:
                dx = self.shake_px
            m = np.float32([[1, 0, dx], [0, 1, dy]])
            img = cv2.warpAffine(img, m, (w, h), borderMode=cv2.BORDER_REPLICATE)
        if self.moved_object:
            # a wooden box, door or bag: skin-like in hue, placed low beside the subject
            x0, y0 = int(0.05 * w), int(0.58 * h)
            cv2.rectangle(img, (x0, y0), (x0 + int(0.13 * w), y0 + int(0.2 * h)), (70, 115, 165), -1)
            cv2.rectangle(img, (x0 + 6, y0 + 6), (x0 + int(0.13 * w) - 6, y0 + 22), (55, 95, 140), -1)
        return img

    def exposed(self, img: np.ndarray) -> np.ndarray:
        return img * self.exposure if self.exposure != 1.0 else img


_LIGHTS = {
    "warm_light": {"light_bgr": (0.74, 0.92, 1.12)},
    "cool_light": {"light_bgr": (1.15, 1.0, 0.82)},
    "side_light": {"light_dir": (0.95, 0.15, 0.28)},
}


def _catalogue() -> dict[str, Appearance]:
    out = {"paper": Appearance("paper")}
    for name, bgr in SHIRTS.items():
        if name != "black":
            out[f"shirt_{name}"] = Appearance(f"shirt_{name}", shirt_bgr=bgr)
    out["shirt_striped"] = Appearance("shirt_striped", shirt_bgr=SHIRTS["white"], stripe_bgr=SHIRTS["navy"])
    for name, bgr in SKIN_TONES.items():
        out[f"skin_{name}"] = Appearance(f"skin_{name}", skin_bgr=bgr)
    for name, kw in _LIGHTS.items():
        out[name] = Appearance(name, **kw)
    out["moved_object"] = Appearance("moved_object", moved_object=True)
    out["exposure_up"] = Appearance("exposure_up", exposure=1.1)
    out["exposure_down"] = Appearance("exposure_down", exposure=0.9)
    out["shake"] = Appearance("shake", shake_px=1)
    out["bright_room"] = Appearance("bright_room", background_gain=2.2)
    # what changes in a bright room: +10 % exposure moves a wall by 20 grey levels, a shake smears its edges
    out["bright_room_exposure"] = Appearance("bright_room_exposure", background_gain=2.2, exposure=1.1)
    out["bright_room_shake"] = Appearance("bright_room_shake", background_gain=2.2, shake_px=1)
    # ordinary clothes and dark skin together, the case the paper's threshold cannot see at all
    out["grey_shirt_dark_skin"] = Appearance(
        "grey_shirt_dark_skin", shirt_bgr=SHIRTS["light_grey"], skin_bgr=SKIN_TONES["dark"]
    )
    # a shirt the colour of the skin: no colour can tell them apart, and the result must say so
    out["shirt_skin"] = Appearance("shirt_skin", shirt_bgr=(128, 160, 212))
    return out


APPEARANCES: dict[str, Appearance] = _catalogue()
LOW_CONTRAST = frozenset({"shirt_skin"})  # variants where the arms cannot be told from the shirt


def appearance(name: str, **changes) -> Appearance:
    """A named variant of :data:`APPEARANCES`, optionally with fields changed."""
    if name not in APPEARANCES:
        raise ValueError(f"unknown appearance {name!r}; choose one of {', '.join(APPEARANCES)}")
    return replace(APPEARANCES[name], **changes) if changes else APPEARANCES[name]
