"""Shifted scenes for ``--env.type=aloha_fast`` / ``aloha_fast_sdn``: other lighting, another table colour, the
same physics.

The paper motivates SDN by local distribution shifts such as novel lighting. ``--env.light_shift=<level>`` and
``--env.table_shift=<level>`` (0, the default, leaves the model as gym-aloha loads it: the training scene) change
what the camera sees through MuJoCo model fields that only the renderer reads:

* lighting (:data:`LIGHTING_LEVELS`): every light's colour (``light_diffuse``, ``light_specular``,
  ``light_ambient``) and the camera headlight's (``vis.headlight.ambient/diffuse/specular``) multiplied by
  ``intensity * tint``, and every light's direction (``light_dir``) turned about the vertical axis and lowered
  toward the horizon (gym-aloha's lights are directional, so their ``light_pos`` has no effect and stays);
* table (:data:`TABLE_LEVELS`): the table geom's colour (``geom_rgba``).

``mj_step`` reads none of these fields, so a state trajectory is the same bit for bit under every shift, and the
segmentation render (geom ids, not colours) gives the same masks; tests check both.

Each level is one fixed scene, without randomness: every episode, seed and arm at a level sees the same shift,
and the episode seed still picks only the objects' poses, so a level's effect on success is one number that a
gauge can measure. The table keeps a flat colour, not a texture: the tabletop is a mesh without texture
coordinates, on which MuJoCo's projected 2D and cube textures draw streaks.

Two flags rather than one ``--env.shift=<name>``: the shifts act on disjoint fields, so they compose (a differently
lit room with another table) without a naming scheme for combinations, each flag is a plain ordered scale of
levels for the gauge, and each is checked against its own allowed values.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from lerobot_sdn.plumbing.errors import SettingRule, setting_rule


@dataclass(frozen=True)
class LightingShift:
    """One lighting level: how every light of the scene is changed."""

    intensity: float
    """Factor on every light's colour (1: as loaded)."""

    tint: tuple[float, float, float]
    """Per-channel (RGB) factor on every light's colour, on top of ``intensity``; (1, 1, 1): white."""

    turn_deg: float
    """Every light's direction turned by this many degrees about the vertical axis (counter-clockwise seen
    from above)."""

    lower_deg: float
    """Every light's direction lowered toward the horizon by this many degrees of elevation."""


LIGHTING_LEVELS: dict[int, LightingShift] = {
    1: LightingShift(0.85, (1.0, 0.9375, 0.875), 20.0, 8.0),
    2: LightingShift(0.70, (1.0, 0.875, 0.75), 40.0, 16.0),
    3: LightingShift(0.55, (1.0, 0.8125, 0.625), 60.0, 24.0),
    4: LightingShift(0.40, (1.0, 0.75, 0.5), 80.0, 32.0),
}
"""``--env.light_shift`` levels: level l dims by 0.15 l, tints a quarter l of the way from white to a warm
(1, 0.75, 0.5), turns by 20 l and lowers by 8 l degrees (gym-aloha's lights shine down at 35.3 and 45 degrees
below the horizon; level 4 leaves 3.3 and 13)."""

TABLE_LEVELS: dict[int, tuple[float, float, float]] = {
    1: (0.35, 0.3, 0.25),
    2: (0.5, 0.4, 0.3),
    3: (0.65, 0.5, 0.35),
    4: (0.8, 0.6, 0.4),
}
"""``--env.table_shift`` levels: the table's RGB a quarter l of the way from gym-aloha's dark grey (0.2, 0.2, 0.2)
to a pale wood (0.8, 0.6, 0.4)."""

TABLE_GEOM = "table"
"""The tabletop geom of gym-aloha's ``scene.xml`` (every task includes it)."""

LEVELS_DOC = "docs/closed_loop.md, section 1"
"""Where the levels are documented for users."""


def turned_and_lowered(directions: np.ndarray, turn_deg: float, lower_deg: float) -> np.ndarray:
    """Unit light directions ``(n, 3)`` (pointing down, ``z < 0``) turned by ``turn_deg`` about the vertical axis
    and lowered by ``lower_deg`` degrees of elevation toward the horizon. A light lowered to or past the horizon
    would no longer shine on the table from above, so it is refused."""
    directions = np.asarray(directions, dtype=np.float64)
    horizontal = directions[:, :2]
    azimuth = np.arctan2(horizontal[:, 1], horizontal[:, 0]) + np.radians(turn_deg)
    elevation = np.arctan2(-directions[:, 2], np.linalg.norm(horizontal, axis=1)) - np.radians(lower_deg)
    if np.any(elevation <= 0):
        raise ValueError(f"lowering by {lower_deg} degrees takes a light to or past the horizon")
    return np.stack([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                     -np.sin(elevation)], axis=1)


def shift_lighting(model: Any, shift: LightingShift) -> None:
    """Change every light of ``model`` (a dm_control ``Physics.model``) in place by ``shift``."""
    colour = shift.intensity * np.asarray(shift.tint)
    for lights in (model.light_diffuse, model.light_specular, model.light_ambient):
        lights[:] = lights * colour
    headlight = model.vis.headlight
    for light in (headlight.ambient, headlight.diffuse, headlight.specular):
        light[:] = light * colour
    model.light_dir[:] = turned_and_lowered(model.light_dir, shift.turn_deg, shift.lower_deg)


def recolour_table(model: Any, rgb: tuple[float, float, float]) -> None:
    """Give ``model``'s table geom the colour ``rgb`` (its alpha stays)."""
    model.geom_rgba[model.name2id(TABLE_GEOM, "geom"), :3] = rgb


def level_rule(field: str, levels: dict[int, Any]) -> SettingRule:
    """The rule of ``--env.<field>``: 0 or one of ``levels``."""
    return setting_rule(f"env.{field}", f"one of {', '.join(map(str, (0, *levels)))}",
                        f"leave it out (or 0) for the training scene, or pick a level from {LEVELS_DOC}")


LIGHT_SHIFT_RULE = level_rule("light_shift", LIGHTING_LEVELS)
TABLE_SHIFT_RULE = level_rule("table_shift", TABLE_LEVELS)


def check_level(rule: SettingRule, level: Any, levels: dict[int, Any]) -> None:
    """Raise ``rule``'s one-line error for a level that is not 0 or one of ``levels``."""
    if isinstance(level, bool) or level not in (0, *levels):
        raise rule.refuse(level)


@dataclass(frozen=True)
class SceneShift:
    """The shifts of one env: a lighting level and a table level, 0 for none."""

    light: int = 0
    """Lighting level: 0 (none) or a key of :data:`LIGHTING_LEVELS`."""

    table: int = 0
    """Table colour level: 0 (none) or a key of :data:`TABLE_LEVELS`."""

    def __post_init__(self) -> None:
        check_level(LIGHT_SHIFT_RULE, self.light, LIGHTING_LEVELS)
        check_level(TABLE_SHIFT_RULE, self.table, TABLE_LEVELS)

    def apply(self, model: Any) -> None:
        """Shift ``model`` (a dm_control ``Physics.model`` as loaded) in place; level 0 writes nothing."""
        if self.light:
            shift_lighting(model, LIGHTING_LEVELS[self.light])
        if self.table:
            recolour_table(model, TABLE_LEVELS[self.table])
