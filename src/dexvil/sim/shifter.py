"""Applying the visual shifts of `dexvil.core.shifts` to a MuJoCo model at each reset, and the distractor objects
added to a scene when an env is made."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from dexvil.core.choices import check as check_choice
from dexvil.core.errors import ConfigError
from dexvil.core.shifts import FACTORS, LEVELS, MAGNITUDES, Factor, Level, Magnitude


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

    for distractor in distractors:
        if scene.ngeom >= scene.maxgeom:
            raise ConfigError("The scene has no room for more distractors: render with a larger max_geom.")
        size = np.full(3, distractor.size)
        mujoco.mjv_initGeom(scene.geoms[scene.ngeom], distractor.kind, size, np.asarray(distractor.position),
                            np.eye(3).ravel(), np.asarray(distractor.rgba, np.float32))
        scene.ngeom += 1
