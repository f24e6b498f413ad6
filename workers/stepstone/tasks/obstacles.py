"""STEPUP and STEPOVER: a step or a thin sill just ahead of one footfall."""

from __future__ import annotations

import mujoco
import numpy as np

from stepstone import gait
from stepstone.characters import kernel as kn
from stepstone.completion import Goal
from stepstone.tasks.base import (
    LIGHT,
    Axis,
    Layout,
    Physics,
    Task,
    add_obstacle_sensors,
    state_parameters,
)

EDGE_AHEAD_M = 0.2  # the obstacle's near edge, ahead of the footfall that invokes
_SILL_WIDTH_M = 0.04
_W1, _W2 = 10.0, 0.1
_IMPULSE_REF_NS = 10.0  # contact and later-step weights (SPEC §3)
_L_HAT_M = (0.4, 0.1, 0.2, 0.2, 0.2, 0.2)
_H_CLEARANCE_M = 0.2  # h-hat = gamma + 0.2 m
# per state (SPEC §2): sagittal targets, cd, dwell; the 3D character adds the
# lateral swing hip and lateral cd (10 per state, 40 in all)
_FIELDS = ("stance_ankle", "swing_ankle", "stance_knee", "swing_knee", "swing_hip", "waist",
           "cd", "cd_lat", "swing_hip_lat", "dwell")
_N_WARM = 1
_N_ON = 8  # footfalls in the region: both feet onto it, then six more
_SILL_LOAD_NS = 10.0  # vertical impulse the sill may carry (a foot brushing it), N·s
# A footfall is on the step when three quarters of its sole are past the edge, at the step's height.
_STEP_GOAL = Goal(region="onto the step", enter_by=1, n_region=_N_ON, on_top=True, heel_margin_m=0.055,
                  edge_heights=2)
_SILL_GOAL = Goal(region="beyond the sill", enter_by=1, n_region=_N_ON, obstacle_width_m=_SILL_WIDTH_M,
                  max_obstacle_load_ns=_SILL_LOAD_NS, edge_heights=2)


def edge_x(layout: Layout) -> float:
    return layout.footfalls_x[_N_WARM - 1] + EDGE_AHEAD_M


def _build_step(spec: mujoco.MjSpec, gamma: float, layout: Layout) -> None:
    gait.add_floor(spec)
    x0 = edge_x(layout)
    spec.worldbody.add_geom(
        name="step", type=mujoco.mjtGeom.mjGEOM_BOX, size=[10.0, 2.0, 0.5],
        pos=[x0 + 10.0, 0, gamma - 0.5], friction=gait.surface(gait.FLOOR_FRICTION),
        contype=1, conaffinity=2, rgba=[0.55, 0.6, 0.7, 1])


def _build_sill(spec: mujoco.MjSpec, gamma: float, layout: Layout) -> None:
    gait.add_floor(spec)
    x0 = edge_x(layout)
    spec.worldbody.add_geom(
        name="sill", type=mujoco.mjtGeom.mjGEOM_BOX, size=[_SILL_WIDTH_M / 2, 2.0, 0.05 + gamma / 2],
        pos=[x0 + _SILL_WIDTH_M / 2, 0, gamma / 2 - 0.05], friction=gait.surface(gait.FLOOR_FRICTION),
        contype=1, conaffinity=2, rgba=[0.7, 0.45, 0.3, 1])
    add_obstacle_sensors(spec, "sill")


def _row(gamma: float, layout: Layout) -> dict:
    return {kn.P_EDGE_X: edge_x(layout)}


def _region_x(gamma: float, layout: Layout) -> float:
    return edge_x(layout)


def _style(records: np.ndarray, k0: int, gamma: float) -> dict[str, float]:
    lengths = records[k0: k0 + 6, kn.R_LEN]
    heights = records[k0: k0 + 2, kn.R_H_EDGE]
    # unwanted contact: seconds of shank or early swing-foot touch, plus the impulse of any
    # non-foot body on the scene in units of _IMPULSE_REF_NS (1 N·s costs as 0.1 s of touch)
    contact = records[k0: k0 + 2, kn.R_CONTACT] + records[k0: k0 + 2, kn.R_IMPULSE] / _IMPULSE_REF_NS
    l_hat = np.asarray(_L_HAT_M)
    return {
        "step_length": float(np.sum((l_hat[:2] - lengths[:2]) ** 2)),
        "swing_height": float(np.sum((gamma + _H_CLEARANCE_M - heights) ** 2)),
        "contact": float(_W1 * np.sum(contact)),
        "later_steps": float(_W2 * np.sum((l_hat[2:] - lengths[2:]) ** 2)),
    }


def _edge_axis(c0: float) -> Axis:
    # c0 per metre of edge offset: the axis's 0.1 m each way earns what the task's whole height does
    return Axis(name="edge", title="the obstacle's distance from the footfall before it, from the nominal",
                unit="m", acts_on="placement", value0=0.0, delta=0.02, lower=-0.15, upper=0.15, c0=c0)


def _make(name: str, title: str, target: float, build, character: str, *, c0: float,
          window_scale: float, goal: Goal, physics: dict[str, Physics]) -> Task:
    from stepstone.characters import get_character

    nominal = get_character(character).nominal_table()
    return Task(
        name=name, character=character, title=title, gamma_unit="m", gamma0=0.0, delta_gamma=0.02,
        gamma_target=target, gamma_limit=target + 0.15, compare_gamma=round(target * 0.6, 2),
        c0=c0, w_theta=0.05,
        parameters=state_parameters(nominal, _FIELDS, [(0,), (1,), (2,), (3,)], character,
                                    window_scale),
        n_warm=_N_WARM, n_task=_N_ON, n_active=2, invoke_on_hand=False, horizon_s=10.0,
        build_scene=build, scene_row=_row, style=_style, goal=goal, region_x=_region_x,
        gamma_name="height", axes=(_edge_axis(round(c0 * target / 0.1, 3)),),
        physics=physics.get(character, Physics()),
    )


# Tuning: both tasks use doubled windows, the farthest STOC2 got; c0 = 3 for STEPUP (at c0 = 1
# STOC2 crawled, its contact term outweighing the reward for advancing), 1 for STEPOVER
# (see docs/measurements.md#obstacle-tuning).
def stepup(character: str = "planar") -> Task:
    return _make("STEPUP", "a large step up", 0.65, _build_step, character, c0=3.0, window_scale=2.0,
                 goal=_STEP_GOAL, physics=LIGHT)


def stepover(character: str = "planar") -> Task:
    return _make("STEPOVER", "stepping over a tall sill", 0.55, _build_sill, character, c0=1.0,
                 window_scale=2.0, goal=_SILL_GOAL, physics=LIGHT)
