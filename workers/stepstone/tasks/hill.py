"""HILL: walk up an incline of gamma degrees that starts one step ahead."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from stepstone import gait
from stepstone.characters import kernel as kn
from stepstone.completion import Goal
from stepstone.tasks.base import LIGHT, Axis, Layout, Physics, Task, state_parameters

_N_WARM = 1
_FOOT_AHEAD_M = 0.25  # the incline's foot, ahead of the second footfall
_RAMP_HALF_M = (15.0, 2.0, 0.5)
_L_HAT_M = 0.2
_FIELDS = ("stance_ankle", "swing_ankle", "stance_knee", "swing_knee", "swing_hip", "waist")


def incline_x(layout: Layout) -> float:
    return layout.footfalls_x[_N_WARM] + _FOOT_AHEAD_M


def add_incline(spec: mujoco.MjSpec, name: str, x0: float, z0: float, gamma: float,
                half_length_m: float = _RAMP_HALF_M[0]) -> tuple[float, float]:
    """An incline of gamma degrees whose surface starts at (x0, z0) and runs 2 half_length_m
    up along the ground; returns where its surface ends (x, z)."""
    a = math.radians(gamma)
    _, half_y, thick = _RAMP_HALF_M
    centre = [x0 + half_length_m * math.cos(a) + thick * math.sin(a), 0,
              z0 + half_length_m * math.sin(a) - thick * math.cos(a)]
    spec.worldbody.add_geom(
        name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=[half_length_m, half_y, thick], pos=centre,
        quat=[math.cos(-a / 2), 0, math.sin(-a / 2), 0],
        friction=gait.surface(gait.FLOOR_FRICTION), contype=1, conaffinity=2,
        rgba=[0.5, 0.65, 0.45, 1])
    return x0 + 2 * half_length_m * math.cos(a), z0 + 2 * half_length_m * math.sin(a)


def _build(spec: mujoco.MjSpec, gamma: float, layout: Layout) -> None:
    gait.add_floor(spec)
    add_incline(spec, "ramp", incline_x(layout), 0.0, gamma)


def _row(gamma: float, layout: Layout) -> dict:
    return {kn.P_ALONG_SLOPE: 1.0}  # step lengths count along the incline


def _region_x(gamma: float, layout: Layout) -> float:
    return incline_x(layout)


# Climbing: the heel on the incline within the first three scored footfalls, then every footfall
# higher than the last, at least 8 on the incline, 2 m along it.
_GOAL = Goal(region="on the incline", missing="did not climb (the feet never got onto the incline)",
             enter_by=2, n_region=8, region_m=2.0, rising=True)


def _style(records: np.ndarray, k0: int, gamma: float) -> dict[str, float]:
    lengths = records[k0 + 4: k0 + 8, kn.R_LEN]
    return {"step_length": float(np.sum((_L_HAT_M - lengths) ** 2))}


def friction_axis(c0: float) -> Axis:
    """Every surface's friction coefficient, from the floor's (c0: the axis's 0.4 down earns what
    the task's whole range does)."""
    return Axis(name="friction", title="every surface's sliding friction coefficient", unit="",
                acts_on="friction", value0=gait.FLOOR_FRICTION, delta=0.05, lower=0.3, upper=1.2, c0=c0)


def make(character: str = "planar") -> Task:
    from stepstone.characters import get_character

    nominal = get_character(character).nominal_table()
    return Task(
        name="HILL", character=character, title="a steep hill", gamma_unit="deg", gamma0=0.0, delta_gamma=3.0,
        gamma_target=30.0, gamma_limit=40.0, compare_gamma=18.0, c0=0.01, w_theta=0.05,
        parameters=state_parameters(nominal, _FIELDS, [(0, 2), (1, 3)], character),
        n_warm=_N_WARM, n_task=8, n_active=10**6, invoke_on_hand=False, horizon_s=16.0,
        build_scene=_build, scene_row=_row, style=_style, goal=_GOAL, region_x=_region_x,
        slope_rad=lambda gamma: math.radians(gamma),
        gamma_name="slope", axes=(friction_axis(0.75),),
        physics=LIGHT.get(character, Physics()),
    )

