"""PUSH: walk while pushing a box of fixed volume whose density is gamma.

The planar box slides (x, z) and does not tip: a crate on a floor.
"""

from __future__ import annotations

import mujoco
import numpy as np

from stepstone import gait
from stepstone.characters import kernel as kn
from stepstone.completion import Goal
from stepstone.tasks import hill
from stepstone.tasks.base import LIGHT, Layout, Physics, Task, add_obstacle_sensors, state_parameters

_BOX_HALF_M = (0.25, 0.6, 0.6)  # 0.5 x 1.2 x 1.2 m = 0.72 m^3
_BOX_VOLUME_M3 = 8 * _BOX_HALF_M[0] * _BOX_HALF_M[1] * _BOX_HALF_M[2]
_BOX_SHELL_KG = 1.0  # a bare box: at gamma = 0 it still has mass
BOX_AHEAD_M = 0.3  # the box's near face, ahead of the footfall before the push (the first)
_FRICTION = 0.8
LOSE_CONTACT_S = 1.5  # hands off the box this long after the push began: lost it
_L_HAT_M = 0.2
_FIELDS = ("stance_ankle", "swing_ankle", "stance_knee", "swing_knee", "swing_hip", "waist",
           "dwell", "elbow")  # both characters: STEPUP's minus cd and lateral hip, plus the elbow


def box_mass_kg(gamma: float) -> float:
    return _BOX_SHELL_KG + gamma * _BOX_VOLUME_M3


def box_centre(near_face_x: float) -> tuple[float, float]:
    """Where the box's centre (its slide joints' origin) stands, x and z, its near face at x."""
    return near_face_x + _BOX_HALF_M[0], _BOX_HALF_M[2] + 0.001


def add_scene(spec: mujoco.MjSpec, gamma: float, near_face_x: float) -> None:
    """The floor and the box (its near face at `near_face_x`) with the kernel's sensors on it."""
    gait.add_floor(spec, friction=_FRICTION)
    x, z = box_centre(near_face_x)
    body = spec.worldbody.add_body(name="box", pos=[x, 0, z])
    body.add_joint(name="box_x", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0])
    body.add_joint(name="box_z", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1])
    body.add_geom(name="box", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(_BOX_HALF_M),
                  mass=box_mass_kg(gamma), friction=gait.surface(_FRICTION),
                  contype=3, conaffinity=3, rgba=[0.6, 0.45, 0.25, 1])
    add_obstacle_sensors(spec, "box", hands=True)


def _build(spec: mujoco.MjSpec, gamma: float, layout: Layout) -> None:
    add_scene(spec, gamma, layout.footfalls_x[0] + BOX_AHEAD_M)


def _row(gamma: float, layout: Layout) -> dict:
    return {kn.P_LOSE_CONTACT_S: LOSE_CONTACT_S}


# The box moves 1.5 m, pushed by the hands: other bodies deliver at most 10 % of the horizontal
# impulse on it (and, as on every task, touch the scene for at most max_body_impulse_ns). The
# scored window lasts until the walker has walked 1.6 m, at least 8 footfalls.
_GOAL = Goal(n_region=8, region_m=1.6, prop_joint="box_x", prop_travel_m=1.5, max_prop_other_share=0.1,
             min_speed_m_s=0.2)


def _style(records: np.ndarray, k0: int, gamma: float) -> dict[str, float]:
    lengths = records[k0 + 2: k0 + 8, kn.R_LEN]
    return {"step_length": float(np.sum((_L_HAT_M - lengths) ** 2))}


# The arms held forward to push (shoulder, elbow). The 3D walker's longer stride brings its
# swing foot against the box's foot if its hands meet the box late: it reaches further
# (docs/measurements.md#a-longer-stride-gait).
_ARM_POSE = {"planar": (0.9, -0.3), "3d": (1.2, -0.2)}


def make(character: str = "planar") -> Task:
    from stepstone.characters import get_character

    arm_pose = _ARM_POSE.get(character, _ARM_POSE["planar"])
    nominal = get_character(character).nominal_table(shoulder=arm_pose[0], elbow=arm_pose[1])
    return Task(
        name="PUSH", character=character, title="pushing a heavy box", gamma_unit="kg/m^3", gamma0=0.0,
        delta_gamma=3.0, gamma_target=28.0, gamma_limit=60.0, compare_gamma=21.0,
        c0=0.003, w_theta=0.05,
        parameters=state_parameters(nominal, _FIELDS, [(0, 2), (1, 3)], character),
        n_warm=10**6, n_task=8, n_active=10**6, invoke_on_hand=True, horizon_s=16.0,
        build_scene=_build, scene_row=_row, style=_style, arm_pose=arm_pose,
        goal=_GOAL, gamma_name="density", axes=(hill.friction_axis(0.21),),
        physics=LIGHT.get(character, Physics()),
    )

