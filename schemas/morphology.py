"""The robot configuration code: parsing, validation, mirroring, labels and sampling.

A code is 16 integers, one (face, c1, c2, c3) group per leg. Legs 3 and 4 are mirror
images of legs 2 and 1, so 7 labels (the ordered face pair of legs 1 and 2 plus their six
joint codes) determine the whole robot. See spec section 1.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from morphid.schemas.constants import (
    CODE_LENGTH,
    FACE_MIRROR,
    NUM_FACES,
    NUM_JOINT_CODES,
    NUM_LEGS,
    RIGHT_FACES,
)
from pydantic import GetCoreSchemaHandler
from pydantic_core import core_schema

LEG_PAIRS: tuple[tuple[int, int], ...] = tuple(itertools.permutations(RIGHT_FACES, 2))
UNORDERED_LEG_PAIRS: tuple[tuple[int, int], ...] = tuple(itertools.combinations(RIGHT_FACES, 2))
# The 7 classifier heads, in Labels order: the leg-pair class, then the codes c1..c3 of the
# right-side legs 1 and 2 (legs 3 and 4 mirror them).
HEAD_NAMES: tuple[str, ...] = ("leg", *(f"leg{leg}_c{c}" for leg in (1, 2) for c in (1, 2, 3)))
# The leg class of each class with legs 1 and 2 renamed: (face1, face2) -> (face2, face1).
RENAMED_LEG_CLASS: tuple[int, ...] = tuple(LEG_PAIRS.index((b, a)) for a, b in LEG_PAIRS)
FAMILY_SIZE = len(LEG_PAIRS) * NUM_JOINT_CODES**6  # 89,579,520 robots
_MIRROR_OF_FACE = {**FACE_MIRROR, **{v: k for k, v in FACE_MIRROR.items()}}


class InvalidCodeError(ValueError):
    """A configuration code that breaks a rule of the family; the message names the rule."""


@dataclass(frozen=True)
class LegCode:
    """One leg: the face it is mounted on and its three 30-degree turn codes."""

    face: int
    c1: int
    c2: int
    c3: int

    @property
    def joints(self) -> tuple[int, int, int]:
        return (self.c1, self.c2, self.c3)

    def mirrored(self) -> LegCode:
        """The leg on the other side: mirrored face, codes c -> (12 - c) mod 12."""
        if self.face not in _MIRROR_OF_FACE:
            raise InvalidCodeError(f"face {self.face} has no mirror face in the family")
        return LegCode(
            _MIRROR_OF_FACE[self.face],
            *((NUM_JOINT_CODES - c) % NUM_JOINT_CODES for c in self.joints),
        )


@dataclass(frozen=True)
class Labels:
    """The 7 classification targets: ordered leg-pair class and the six right-side joints."""

    leg: int
    joints: tuple[int, int, int, int, int, int]

    @property
    def leg_unordered(self) -> int:
        return unordered_leg_class(self.leg)


@dataclass(frozen=True)
class RobotCode:
    """A valid member of the robot family. Construct with `parse`, `from_values` or
    `from_right_legs`; every constructor validates."""

    legs: tuple[LegCode, LegCode, LegCode, LegCode]

    def __post_init__(self) -> None:
        _validate(self.legs)

    @classmethod
    def parse(cls, text: str) -> RobotCode:
        tokens = str(text).strip().split("_")
        try:
            values = [int(t) for t in tokens]
        except ValueError:
            raise InvalidCodeError(
                f"code {text!r} must be 16 integers joined by underscores, e.g. 10_9_3_11_6_0_1_0_9_0_11_0_14_3_9_1"
            ) from None
        return cls.from_values(values)

    @classmethod
    def from_values(cls, values: Sequence[int]) -> RobotCode:
        values = [int(v) for v in values]
        if len(values) != CODE_LENGTH:
            raise InvalidCodeError(f"a code has {CODE_LENGTH} integers, got {len(values)}")
        groups = [values[4 * k : 4 * k + 4] for k in range(NUM_LEGS)]
        return cls(tuple(LegCode(*g) for g in groups))  # type: ignore[arg-type]

    @classmethod
    def from_right_legs(cls, leg1: LegCode, leg2: LegCode) -> RobotCode:
        """The symmetric robot whose legs 4 and 3 mirror legs 1 and 2."""
        return cls((leg1, leg2, leg2.mirrored(), leg1.mirrored()))

    @classmethod
    def from_labels(cls, labels: Labels) -> RobotCode:
        if not 0 <= labels.leg < len(LEG_PAIRS):
            raise InvalidCodeError(f"leg class must be in 0..{len(LEG_PAIRS) - 1}, got {labels.leg}")
        face1, face2 = LEG_PAIRS[labels.leg]
        j = labels.joints
        return cls.from_right_legs(LegCode(face1, *j[:3]), LegCode(face2, *j[3:]))

    @property
    def values(self) -> tuple[int, ...]:
        return tuple(v for leg in self.legs for v in (leg.face, *leg.joints))

    @property
    def labels(self) -> Labels:
        leg1, leg2 = self.legs[0], self.legs[1]
        return Labels(LEG_PAIRS.index((leg1.face, leg2.face)), (*leg1.joints, *leg2.joints))

    def __str__(self) -> str:
        return "_".join(str(v) for v in self.values)

    @classmethod
    def __get_pydantic_core_schema__(cls, source: Any, handler: GetCoreSchemaHandler) -> core_schema.CoreSchema:
        """In pydantic models and TypeAdapters a code is its text form, parsed (and so
        validated) on the way in."""
        return core_schema.no_info_plain_validator_function(
            lambda value: value if isinstance(value, RobotCode) else cls.parse(value),
            serialization=core_schema.to_string_ser_schema(),
        )


def _validate(legs: Sequence[LegCode]) -> None:
    for k, leg in enumerate(legs, start=1):
        if not 0 <= leg.face < NUM_FACES:
            raise InvalidCodeError(f"leg {k}: face must be in 0..{NUM_FACES - 1}, got {leg.face}")
        for name, c in zip(("c1", "c2", "c3"), leg.joints):
            if not 0 <= c < NUM_JOINT_CODES:
                raise InvalidCodeError(f"leg {k}: {name} must be in 0..{NUM_JOINT_CODES - 1}, got {c}")
    for k in (0, 1):
        if legs[k].face not in RIGHT_FACES:
            raise InvalidCodeError(
                f"leg {k + 1}: face must be one of {list(RIGHT_FACES)} (right side, middle or "
                f"bottom layer), got {legs[k].face}"
            )
    if legs[0].face == legs[1].face:
        raise InvalidCodeError(f"legs 1 and 2 must be on distinct faces, both are on {legs[0].face}")
    for k, source in ((3, 0), (2, 1)):
        expected = legs[source].mirrored()
        if legs[k] != expected:
            raise InvalidCodeError(
                f"leg {k + 1} must mirror leg {source + 1}: expected "
                f"{'_'.join(map(str, (expected.face, *expected.joints)))}, got "
                f"{'_'.join(map(str, (legs[k].face, *legs[k].joints)))}"
            )


def unordered_leg_class(leg_class: int) -> int:
    """The 15-class label of the authors' release: the face pair with the lower face first."""
    pair = tuple(sorted(LEG_PAIRS[leg_class]))
    return UNORDERED_LEG_PAIRS.index(pair)  # type: ignore[arg-type]


def joint_distance(predicted: np.ndarray | int, true: np.ndarray | int) -> np.ndarray:
    """Circular distance between joint codes on the 12-step dial, in 0..6."""
    d = np.abs(np.asarray(predicted) - np.asarray(true)) % NUM_JOINT_CODES
    return np.minimum(d, NUM_JOINT_CODES - d)


def sample_code(rng: np.random.Generator) -> RobotCode:
    """A uniformly drawn member of the family (validity filter not applied)."""
    face1, face2 = LEG_PAIRS[int(rng.integers(len(LEG_PAIRS)))]
    j = [int(c) for c in rng.integers(NUM_JOINT_CODES, size=6)]
    return RobotCode.from_right_legs(LegCode(face1, *j[:3]), LegCode(face2, *j[3:]))
