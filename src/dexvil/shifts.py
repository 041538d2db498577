"""Visual shifts: named, seeded changes of what the camera sees, drawn again at every episode's reset.

A shift is a function of (factor, level, episode seed): the same seed gives the same picture. Every factor
changes only what MuJoCo draws (lights, cameras, materials, geom colours, extra scene geoms): the physics, and so
the expert's compact state and labels, are those of the unshifted episode (tests/test_shifts.py checks both).
Factors combine: each draws from its own stream of the episode seed, so a combination shows each factor as it
is alone. Magnitudes (`MAGNITUDES`) follow RL-ViGen's Adroit settings (Yuan et al., NeurIPS 2023) where it has
the factor (lighting, camera pose, field of view), and The Colosseum's kinds otherwise (colours, textures,
distractors; Pumacay et al., RSS 2024).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from dexvil.choices import check as check_choice
from dexvil.choices import names
from dexvil.errors import ConfigError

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


@dataclass(frozen=True)
class Distractor:
    """An extra object drawn in the scene only (no physics): a sphere or a box on the table."""

    kind: int
    """mjtGeom: sphere or box"""
    size: float
    position: tuple[float, float, float]
    rgba: tuple[float, float, float, float]


class Shifter:
    """Applies shifts to one env's model: `apply(seed)` restores the scene, then draws each factor from `seed`."""

    def __init__(self, model: Any, object_bodies: Sequence[str], factors: Sequence[str], level: str) -> None:
        import mujoco

        check_choice(Level, level, "shift level")
        self.factors, self.level, self.model = tuple(factors), level, model
        for factor in self.factors:
            check_choice(Factor, factor, "shift factor")
        table = model.body("table").id
        objects = [model.body(name).id for name in object_bodies]
        self._table_geoms = self._visible_geoms(np.isin(model.geom_bodyid, [table]))
        self._object_geoms = self._visible_geoms(np.isin(model.geom_bodyid, objects))
        self._ground_geoms = self._visible_geoms((model.geom_bodyid == 0) & (model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE))
        top = self._table_geoms[np.argmax(model.geom_size[self._table_geoms, 0] * model.geom_size[self._table_geoms, 1])]
        self._table_top = (float(model.geom_pos[top, 2] + model.geom_size[top, 2]), float(model.geom_size[top, 0]))
        self._textures = {kind: np.flatnonzero(model.tex_type == kind) for kind in np.unique(model.tex_type)}
        self._fields = ("light_pos", "light_diffuse", "light_ambient", "cam_pos", "cam_quat", "cam_fovy",
                        "geom_rgba", "geom_matid", "mat_rgba", "mat_texid")
        self._defaults = {name: getattr(model, name).copy() for name in self._fields}
        self.distractors: list[Distractor] = []

    def _visible_geoms(self, mask: np.ndarray) -> np.ndarray:
        """The geoms of `mask` MuJoCo draws by default: groups 0-2, not fully transparent."""
        model = self.model
        alpha = np.where(model.geom_matid >= 0, model.mat_rgba[np.maximum(model.geom_matid, 0), 3], model.geom_rgba[:, 3])
        return np.flatnonzero(mask & (model.geom_group <= 2) & (alpha > 0))

    def apply(self, seed: int) -> None:
        """The scene as `seed`'s episode shows it under this shifter's factors and level."""
        for name in self._fields:
            getattr(self.model, name)[:] = self._defaults[name]
        self.distractors = []
        for factor in self.factors:
            rng = np.random.default_rng([int(seed), FACTORS.index(factor), LEVELS.index(self.level)])
            getattr(self, f"_{factor}")(rng, MAGNITUDES[factor, self.level])

    # ------------------------------------------------------------ factors
    def _lighting(self, rng: np.random.Generator, m: Magnitude) -> None:
        model, count = self.model, self.model.nlight
        model.light_pos[:] += rng.uniform(-1, 1, (count, 3)) * np.asarray(m.light_offset)
        scale = rng.uniform(*m.light_scale, (count, 1))
        model.light_diffuse[:] = np.clip(model.light_diffuse * scale + rng.uniform(-m.light_tint, m.light_tint,
                                                                                   (count, 3)), 0, 1)
        model.light_ambient[:] = np.clip(model.light_ambient * scale, 0, 1)

    def _camera_pose(self, rng: np.random.Generator, m: Magnitude) -> None:
        model, count = self.model, self.model.ncam
        model.cam_pos[:] += rng.uniform(-m.camera_offset, m.camera_offset, (count, 3))
        turned = model.cam_quat + rng.uniform(-m.camera_turn, m.camera_turn, (count, 4))
        model.cam_quat[:] = turned / np.linalg.norm(turned, axis=1, keepdims=True)

    def _fov(self, rng: np.random.Generator, m: Magnitude) -> None:
        self.model.cam_fovy[:] = np.clip(self.model.cam_fovy + rng.uniform(*m.fov, self.model.ncam), 5, 170)

    def _table_color(self, rng: np.random.Generator, m: Magnitude) -> None:
        self._recolour(self._table_geoms, rng, m.blend)

    def _table_texture(self, rng: np.random.Generator, m: Magnitude) -> None:
        self._retexture(self._table_geoms, rng)
        if m.blend:
            self._recolour(self._table_geoms, rng, m.blend, keep_texture=True)

    def _object_color(self, rng: np.random.Generator, m: Magnitude) -> None:
        self._recolour(self._object_geoms, rng, m.blend)

    def _background(self, rng: np.random.Generator, m: Magnitude) -> None:
        if m.retexture:
            self._retexture(self._ground_geoms, rng)
        self._recolour(self._ground_geoms, rng, m.blend, keep_texture=True)

    def _distractors(self, rng: np.random.Generator, m: Magnitude) -> None:
        import mujoco

        top, half = self._table_top
        for _ in range(rng.integers(m.distractors[0], m.distractors[1] + 1)):
            size = float(rng.uniform(*m.distractor_radius))
            radius, angle = rng.uniform(m.distractor_inner, half - size), rng.uniform(0, 2 * np.pi)
            x, y = np.clip([radius * np.cos(angle), radius * np.sin(angle)], -(half - size), half - size)
            kind = int(rng.choice([mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_BOX]))
            self.distractors.append(Distractor(kind, size, (float(x), float(y), top + size),
                                               (*map(float, rng.uniform(0, 1, 3)), 1.0)))

    # ------------------------------------------------------------ helpers
    def _recolour(self, geoms: np.ndarray, rng: np.random.Generator, blend: float, keep_texture: bool = False) -> None:
        """Mix one random colour into `geoms`' colours (their materials' where they have one)."""
        colour = rng.uniform(0, 1, 3)
        model = self.model
        materials = np.unique(model.geom_matid[geoms][model.geom_matid[geoms] >= 0])
        if keep_texture:
            model.mat_rgba[materials, :3] = (1 - blend) * model.mat_rgba[materials, :3] + blend * colour
            plain = geoms[model.geom_matid[geoms] < 0]
        else:
            plain = geoms
            shade = np.where(model.geom_matid[geoms, None] >= 0, model.mat_rgba[np.maximum(model.geom_matid[geoms], 0), :3],
                             model.geom_rgba[geoms, :3])
            model.geom_rgba[geoms, :3] = shade  # a material's colour, before the material goes
            model.geom_matid[geoms] = -1
        model.geom_rgba[plain, :3] = (1 - blend) * model.geom_rgba[plain, :3] + blend * colour

    def _retexture(self, geoms: np.ndarray, rng: np.random.Generator) -> None:
        """Give `geoms`' materials another of the scene's textures of the same kind (2-D or cube)."""
        model = self.model
        for material in np.unique(model.geom_matid[geoms][model.geom_matid[geoms] >= 0]):
            roles = np.flatnonzero(model.mat_texid[material] >= 0)
            for role in roles:
                current = model.mat_texid[material, role]
                others = self._textures[model.tex_type[current]]
                others = others[others != current]
                if len(others):
                    model.mat_texid[material, role] = rng.choice(others)


def add_distractors(scene: Any, distractors: Sequence[Distractor]) -> None:
    """Append the distractors to a scene `mjv_updateScene` has filled (drawn, not simulated)."""
    import mujoco

    for distractor in distractors:
        if scene.ngeom >= scene.maxgeom:
            raise ConfigError("The scene has no room for more distractors: render with a larger max_geom.")
        size = np.full(3, distractor.size)
        mujoco.mjv_initGeom(scene.geoms[scene.ngeom], distractor.kind, size, np.asarray(distractor.position),
                            np.eye(3).ravel(), np.asarray(distractor.rgba, np.float32))
        scene.ngeom += 1
