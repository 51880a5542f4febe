"""The subject's upper-body model: link sizes and shapes (DESIGN.md, Body model).

World frame: right-handed, metres, origin at the waist centre, +Y up, the
subject faces +Z, +X points to the subject's left.

The model is made of simple solids so that its image can be rendered exactly
under perspective by ray casting (see :mod:`armpose_gpu.model.solids`):

* torso: an axis-aligned box, ``torso_width`` x ``torso_depth``, from
  ``torso_bottom`` below the waist to ``torso_top`` above the shoulder joints;
* neck: a capsule of ``neck_radius`` and ``neck_length`` above the torso top;
* head: an ellipsoid ``head_width`` x ``head_height`` x ``head_depth`` on the neck;
* each arm: capsules for the upper arm, forearm and hand, starting at the
  shoulder joint ``(+-shoulder_width/2, shoulder_height, 0)``. The shirt
  covers the upper arm from the shoulder joint to ``sleeve_length`` along it;
  the rest of the arm is skin.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

from .._checks import check_finite_positive, read_json

__all__ = ["BodyModel", "side_sign"]


# no link, radius or offset of a person's upper body is longer than this (metres)
MAX_LENGTH = 1.5


@dataclass(frozen=True, kw_only=True)
class BodyModel:
    """Link sizes of the subject, in metres; every field has an adult default.

    Examples
    --------
    >>> body = BodyModel(upper_arm_length=0.30)
    >>> body.shoulder_position("left")
    (0.19, 0.5, 0.0)
    """

    shoulder_width: float = 0.38
    shoulder_height: float = 0.50
    upper_arm_length: float = 0.29
    forearm_length: float = 0.25
    hand_length: float = 0.18
    sleeve_length: float = 0.10
    upper_arm_radius: float = 0.045
    forearm_radius: float = 0.037
    hand_radius: float = 0.035
    torso_width: float = 0.28
    torso_depth: float = 0.20
    torso_top: float = 0.04
    torso_bottom: float = 0.25
    neck_length: float = 0.09
    neck_radius: float = 0.055
    head_width: float = 0.16
    head_height: float = 0.23
    head_depth: float = 0.20
    name: str = field(default="default adult")

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if f.name == "name":
                if not isinstance(self.name, str):
                    raise ValueError(f"BodyModel.name must be a string, got {self.name!r}")
                continue
            allow_zero = f.name in ("sleeve_length", "torso_top", "torso_bottom")
            v = check_finite_positive(f"BodyModel.{f.name}", getattr(self, f.name), allow_zero=allow_zero)
            if v > MAX_LENGTH:
                raise ValueError(
                    f"BodyModel.{f.name} is {v:g} m, more than any person's ({MAX_LENGTH:g} m); "
                    "body sizes are in metres"
                )
            object.__setattr__(self, f.name, v)
        if self.sleeve_length >= self.upper_arm_length:
            raise ValueError(
                f"BodyModel.sleeve_length ({self.sleeve_length}) must be shorter than "
                f"upper_arm_length ({self.upper_arm_length}): the sleeve would hide the whole upper arm"
            )
        if self.hand_length <= self.hand_radius:
            raise ValueError(
                f"BodyModel.hand_length ({self.hand_length}) must be longer than hand_radius ({self.hand_radius})"
            )
        if self.torso_width >= self.shoulder_width:
            raise ValueError(
                f"BodyModel.torso_width ({self.torso_width}) must be less than shoulder_width "
                f"({self.shoulder_width}), the distance between the shoulder joints"
            )

    # -- geometry -----------------------------------------------------------------
    def shoulder_position(self, side: str) -> tuple[float, float, float]:
        """World position of a shoulder joint; ``side`` is ``"left"`` or ``"right"``."""
        sign = side_sign(side)
        return (sign * self.shoulder_width / 2, self.shoulder_height, 0.0)

    @property
    def neck_base(self) -> tuple[float, float, float]:
        return (0.0, self.shoulder_height + self.torso_top, 0.0)

    @property
    def head_centre(self) -> tuple[float, float, float]:
        # the chin overlaps the top of the neck a little
        return (0.0, self.shoulder_height + self.torso_top + self.neck_length + 0.4 * self.head_height, 0.0)

    @property
    def arm_length(self) -> float:
        return self.upper_arm_length + self.forearm_length + self.hand_length

    def scaled_radii(self, factor: float) -> BodyModel:
        """The same body with every radius and the torso and head sizes scaled."""
        factor = check_finite_positive("factor", factor)
        names = (
            "upper_arm_radius",
            "forearm_radius",
            "hand_radius",
            "torso_depth",
            "neck_radius",
            "head_width",
            "head_depth",
        )
        return dataclasses.replace(
            self, **{n: getattr(self, n) * factor for n in names}, name=f"{self.name} x{factor:g} radii"
        )

    # -- serialisation -----------------------------------------------------------
    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> BodyModel:
        if not isinstance(data, dict):
            raise ValueError(f"a body model must be a JSON object of link sizes, got {type(data).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown body model field(s) {unknown}; known fields: {sorted(known)}")
        return cls(**data)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> BodyModel:
        data = read_json(path, "body model file")
        try:
            return cls.from_dict(data)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"body model file {path}: {exc}") from None


def side_sign(side: str) -> float:
    """+1 for the subject's left arm, -1 for the right (the sign of its world X)."""
    if side == "left":
        return 1.0
    if side == "right":
        return -1.0
    raise ValueError(f"side must be 'left' or 'right', got {side!r}")
