"""ICE: walk onto ice whose friction coefficient is gamma.

Friction grips (elliptic cones, impratio 10), and gliding on the starting speed
is not walking: the scored steps must keep a mean forward speed, and the slip
of each stance foot is part of the objective.
"""

from __future__ import annotations

import mujoco
import numpy as np

from stepstone import gait
from stepstone.characters import kernel as kn
from stepstone.completion import Goal
from stepstone.tasks.base import LEGS_COLLIDE, Axis, Layout, Physics, Task, state_parameters

_N_WARM = 1
_ICE_AHEAD_M = 0.25  # the ice's edge, ahead of the invoking footfall
_L_HAT_M = 0.2
_IMPRATIO = 10.0
MAX_SLIP_M = 0.03  # more in one step is lost footing (0.008 m is the foot's roll)
# STEPUP's without cd (the 3D character keeps its lateral swing hip)
_FIELDS = ("stance_ankle", "swing_ankle", "stance_knee", "swing_knee", "swing_hip", "waist",
           "swing_hip_lat", "dwell")


def ice_x(layout: Layout) -> float:
    return layout.footfalls_x[_N_WARM - 1] + _ICE_AHEAD_M


FLOOR_RGBA, ICE_RGBA = [0.85, 0.85, 0.8, 1], [0.75, 0.9, 1.0, 1]


def slippery_contacts(spec: mujoco.MjSpec) -> None:
    """The contact model for walking on ice: elliptic friction cones that grip (impratio)."""
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = _IMPRATIO


def add_ground(spec: mujoco.MjSpec, name: str, lo: float, hi: float, mu: float, rgba) -> None:
    """A stretch of level ground from x = lo to hi with friction coefficient mu."""
    spec.worldbody.add_geom(
        name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=[(hi - lo) / 2, 2.0, 0.5],
        pos=[(hi + lo) / 2, 0, -0.5], friction=gait.surface(mu), contype=1,
        conaffinity=2, rgba=rgba)


def _build(spec: mujoco.MjSpec, gamma: float, layout: Layout) -> None:
    slippery_contacts(spec)
    x0 = ice_x(layout)
    add_ground(spec, "floor", -20.0, x0, gait.FLOOR_FRICTION, FLOOR_RGBA)
    add_ground(spec, "ice", x0, x0 + 40.0, gamma, ICE_RGBA)


# gamma0: the lowest friction the nominal gait supports. The paper's 0.18 is its own gait's;
# the 3D gait's (simbicon3d's nominal table) is 0.34 (see docs/measurements.md#a-longer-stride-gait).
_GAMMA0 = {"planar": 0.18, "3d": 0.34}
_GAMMA0_NEW = max(_GAMMA0.values())  # a character not measured yet starts where the surer one does


def _row(gamma: float, layout: Layout) -> dict:
    return {}


def _region_x(gamma: float, layout: Layout) -> float:
    return ice_x(layout)


# Across the ice: the heel on it within the first three scored footfalls, then at least 8
# footfalls on it covering 2.5 m.
_GOAL = Goal(region="on the ice", enter_by=2, n_region=8, region_m=2.5, min_speed_m_s=0.4, max_slip_m=MAX_SLIP_M)


def _style(records: np.ndarray, k0: int, gamma: float) -> dict[str, float]:
    lengths = records[k0 + 2: k0 + 8, kn.R_LEN]
    slips = records[k0 + 2: k0 + 8, kn.R_SLIP]
    return {"step_length": float(np.sum((_L_HAT_M - lengths) ** 2)),
            "slip": float(np.sum(slips ** 2))}


def make(character: str = "planar") -> Task:
    from stepstone.characters import get_character

    nominal = get_character(character).nominal_table()
    return Task(
        name="ICE", character=character, title="walking on ice", gamma_unit="friction coefficient",
        gamma0=_GAMMA0.get(character, _GAMMA0_NEW), delta_gamma=-0.03, gamma_target=0.08, gamma_limit=0.04,
        compare_gamma=0.11,
        c0=1.0, w_theta=0.05,
        parameters=state_parameters(nominal, _FIELDS, [(0,), (1,), (2,), (3,)], character),
        n_warm=_N_WARM, n_task=8, n_active=10**6, invoke_on_hand=False, horizon_s=16.0,
        build_scene=_build, scene_row=_row, style=_style, goal=_GOAL,
        region_x=_region_x, gamma_name="friction", axes=(backpack_axis(),),
        physics=LEGS_COLLIDE.get(character, Physics()),
    )


def backpack_axis() -> Axis:
    """A load on the torso's back, 0 to 20 kg in steps of 1 (c0: 10 kg earns what the task's whole
    range of friction does, 0.1)."""
    return Axis(name="backpack", title="a load strapped to the torso's back", unit="kg", acts_on="backpack",
                value0=0.0, delta=1.0, lower=0.0, upper=20.0, c0=0.01)

