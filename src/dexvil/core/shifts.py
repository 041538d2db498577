"""Visual shifts: named, seeded changes of what the camera sees, drawn again at every episode's reset.

A shift is a function of (factor, level, episode seed): the same seed gives the same picture. Every factor
changes only what MuJoCo draws (lights, cameras, materials, geom colours, extra scene geoms): the physics, and so
the expert's compact state and labels, are those of the unshifted episode (tests/test_shifts.py checks both).
Factors combine: each draws from its own stream of the episode seed, so a combination shows each factor as it
is alone. Magnitudes (`MAGNITUDES`) follow RL-ViGen's Adroit settings (Yuan et al., NeurIPS 2023) where it has
the factor (lighting, camera pose, field of view), and The Colosseum's kinds otherwise (colours, textures,
distractors; Pumacay et al., RSS 2024). `dexvil.sim.shifter` applies them to a MuJoCo model.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from dexvil.core.choices import check as check_choice
from dexvil.core.choices import names

Factor = Literal["lighting", "camera_pose", "fov", "table_color", "table_texture", "object_color", "background",
                 "distractors"]
Level = Literal["easy", "hard"]
FACTORS = names(Factor)
LEVELS = names(Level)


@dataclass(frozen=True)
class Magnitude:
    """How far one factor moves at one level (each value a uniform range, or a count / blend)."""

    light_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """± metres added to each light's x, y, z"""
    light_scale: tuple[float, float] = (1.0, 1.0)
    """range of the factor on each light's diffuse (and ambient) intensity"""
    light_tint: float = 0.0
    """± added to each colour channel of each light's diffuse"""
    camera_offset: float = 0.0
    """± metres added to each camera's x, y, z"""
    camera_turn: float = 0.0
    """± added to each component of each camera's orientation quaternion (then normalised)"""
    fov: tuple[float, float] = (0.0, 0.0)
    """degrees added to each camera's vertical field of view"""
    blend: float = 0.0
    """colour: the share of a random colour mixed into the original (1: the random colour itself)"""
    retexture: bool = False
    """swap the texture for another of the scene's"""
    distractors: tuple[int, int] = (0, 0)
    """how many extra objects (min, max)"""
    distractor_radius: tuple[float, float] = (0.0, 0.0)
    """their size, metres"""
    distractor_inner: float = 0.0
    """their least distance from the table's centre (the workspace), metres"""


MAGNITUDES: dict[tuple[str, str], Magnitude] = {
    ("lighting", "easy"): Magnitude(light_offset=(0.5, 0.5, 0.2), light_scale=(0.7, 1.4), light_tint=0.1),
    ("lighting", "hard"): Magnitude(light_offset=(1.0, 1.0, 0.5), light_scale=(0.4, 2.5), light_tint=0.2),
    ("camera_pose", "easy"): Magnitude(camera_offset=0.03, camera_turn=0.03),
    ("camera_pose", "hard"): Magnitude(camera_offset=0.07, camera_turn=0.08),
    ("fov", "easy"): Magnitude(fov=(-4.0, 5.0)),
    ("fov", "hard"): Magnitude(fov=(-10.0, 10.0)),
    ("table_color", "easy"): Magnitude(blend=0.5),
    ("table_color", "hard"): Magnitude(blend=1.0),
    ("table_texture", "easy"): Magnitude(retexture=True),
    ("table_texture", "hard"): Magnitude(retexture=True, blend=0.5),
    ("object_color", "easy"): Magnitude(blend=0.5),
    ("object_color", "hard"): Magnitude(blend=1.0),
    ("background", "easy"): Magnitude(blend=0.5),
    ("background", "hard"): Magnitude(blend=1.0, retexture=True),
    ("distractors", "easy"): Magnitude(distractors=(1, 2), distractor_radius=(0.02, 0.035), distractor_inner=0.25),
    ("distractors", "hard"): Magnitude(distractors=(3, 5), distractor_radius=(0.03, 0.06), distractor_inner=0.1),
}
"""(factor, level) -> what it changes and by how much."""


def parse_factors(text: str | Sequence[str]) -> tuple[str, ...]:
    """Factors from "a,b" (or a sequence; "all": every factor), each checked."""
    items = [item.strip() for part in ([text] if isinstance(text, str) else text) for item in part.split(",")]
    factors = FACTORS if items == ["all"] else tuple(item for item in items if item)
    for factor in factors:
        check_choice(Factor, factor, "shift factor")
    return factors
