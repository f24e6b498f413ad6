"""The 3D biped: a 70 kg SIMBICON walker with a waist, ball hips and two-link arms (SPEC §1b).

Human proportions (thigh 0.47 m, shank 0.46 m, hips 0.10 m either side of the
pelvis, box feet 0.22 x 0.10 m). A free joint ("root") carries the pelvis; the
chest turns on a sagittal waist hinge and carries the head and the arms. Hips
are ball joints (three motors each, torques about the thigh's own x, y, z
axes); knees are hinges; ankles have a pitch and a roll hinge.

The sagittal hinges turn about -y, as the planar character's do, so the same
signs hold: hip flexion is +, knee flexion is -, ankle toe-up is +, shoulder
forward is +, elbow flexion is -, and a positive waist angle bends the chest
backwards. Walking is along +x, y is lateral (left +), z up. Every joint has
armature 0.01 (without it, it falls within a second); 1 ms Euler steps.
"""

from __future__ import annotations

import mujoco

from stepstone.characters import planar

_TIMESTEP_S = 0.001
_THIGH_M = 0.47
_SHANK_M = 0.46
_ANKLE_HEIGHT_M = 0.07  # ankle joint above the sole
_HIP_Y_M = 0.10
_HIP_HEIGHT_M = _THIGH_M + _SHANK_M + _ANKLE_HEIGHT_M

# Peak joint torques a strong adult produces (N·m), the actuators' ctrlrange;
# each of a ball hip's three motors has the hip's limit.
_TORQUE_LIMIT_NM = {
    "waist": 150.0,
    "hip": 250.0,
    "knee": 250.0,
    "ankle": 120.0,
    "ankle_roll": 80.0,
    "shoulder": 60.0,
    "elbow": 40.0,
}


def _leg(side: str, y: float) -> str:
    half = _ANKLE_HEIGHT_M / 2
    return f"""
      <body name="{side}_thigh" pos="0 {y} 0">
        <joint name="{side}_hip" type="ball" range="0 2.2"/>
        <geom name="{side}_thigh" type="capsule" fromto="0 0 0 0 0 -{_THIGH_M}" size="0.06" mass="7"/>
        <body name="{side}_shank" pos="0 0 -{_THIGH_M}">
          <joint name="{side}_knee" range="-2.6 0.05"/>
          <geom name="{side}_shank" type="capsule" fromto="0 0 -0.04 0 0 -{_SHANK_M - 0.04}" size="0.045"
                mass="3.5"/>
          <site name="{side}_shank" type="capsule" fromto="0 0 -0.06 0 0 -{_SHANK_M - 0.08}" size="0.06"/>
          <body name="{side}_foot" pos="0 0 -{_SHANK_M}">
            <joint name="{side}_ankle" range="-1 1"/>
            <joint name="{side}_ankle_roll" axis="1 0 0" range="-0.6 0.6"/>
            <geom name="{side}_foot" type="box" size="0.11 0.05 {half}" mass="1" pos="0.05 0 -{half}" condim="4"/>
            <site name="{side}_foot" type="sphere" pos="0.05 0 -{half}" size="0.01"/>
            <site name="{side}_sole" pos="0.05 0 -{half}" size="0.12 0.06 {half + 0.01}"/>
          </body>
        </body>
      </body>"""


def _arm(side: str, y: float) -> str:
    return f"""
        <body name="{side}_upper_arm" pos="0 {y} 0.42">
          <joint name="{side}_shoulder" range="-3 3"/>
          <geom name="{side}_upper_arm" type="capsule" fromto="0 0 0 0 0 -0.28" size="0.04" mass="2"/>
          <body name="{side}_forearm" pos="0 0 -0.29">
            <joint name="{side}_elbow" range="-2.6 0"/>
            <geom name="{side}_forearm" type="capsule" fromto="0 0 0 0 0 -0.27" size="0.035" mass="1.5"/>
            <site name="{side}_hand" type="sphere" pos="0 0 -0.29" size="0.07"/>
          </body>
        </body>"""


def _motors(side: str) -> str:
    lim = _TORQUE_LIMIT_NM
    out = [f'<motor name="{side}_hip_{axis}" joint="{side}_hip" gear="{gear}" '
           f'ctrlrange="-{lim["hip"]} {lim["hip"]}"/>'
           for axis, gear in (("x", "1 0 0"), ("y", "0 1 0"), ("z", "0 0 1"))]
    for joint in ("knee", "ankle", "ankle_roll", "shoulder", "elbow"):
        out.append(f'<motor name="{side}_{joint}" joint="{side}_{joint}" ctrlrange="-{lim[joint]} {lim[joint]}"/>')
    return "\n    ".join(out)


# The joints whose torque (motor + stop) is checked; a ball hip's load is its largest motor
# plus its cone stop's torque.
LOAD_JOINTS = planar.LOAD_JOINTS + ("r_ankle_roll", "l_ankle_roll")


# Geoms of the character collide with the world only (contype 2, conaffinity 1);
# world geoms use contype 1, conaffinity 2; movable props use 3 / 3.
def _xml() -> str:
    waist = _TORQUE_LIMIT_NM["waist"]
    return f"""
<mujoco model="biped3d">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{_TIMESTEP_S}" integrator="Euler"/>
  <default>
    <joint type="hinge" axis="0 -1 0" armature="0.01" damping="0.5"/>
    <geom contype="2" conaffinity="1" solref="{planar.CONTACT_SOLREF}" friction="0.01 0.0001 0.0001"
          rgba="0.8 0.6 0.4 1"/>
    <site type="box" rgba="0 0 0 0"/>
  </default>
  <worldbody>
    <light pos="0 -3 4" dir="0 1 -1"/>
    <body name="pelvis" pos="0 0 {_HIP_HEIGHT_M + 0.005}">
      <freejoint name="root"/>
      <geom name="pelvis" type="box" size="0.09 0.14 0.08" pos="0 0 0.06" mass="12"/>
      <body name="torso" pos="0 0 0.15">
        <joint name="waist" range="-1 1"/>
        <geom name="torso" type="box" size="0.10 0.15 0.20" pos="0 0 0.21" mass="22"/>
        <geom name="head" type="sphere" pos="0 0 0.58" size="0.10" mass="6"/>
        {_arm("r", -0.21)}
        {_arm("l", 0.21)}
      </body>
      {"".join(_leg(side, y) for side, y in (("r", -_HIP_Y_M), ("l", _HIP_Y_M)))}
    </body>
  </worldbody>
  <actuator>
    <motor name="waist" joint="waist" ctrlrange="-{waist} {waist}"/>
    {"".join(_motors(side) for side in ("r", "l"))}
  </actuator>
  <sensor>{planar.sensors_xml(LOAD_JOINTS)}
  </sensor>
</mujoco>
"""


XML = _xml()

SIDES = ("r", "l")


def make_spec() -> mujoco.MjSpec:
    """A fresh spec of the character alone, for a scene to add terrain to.

    Its userdata is the controller's (the scheme of planar_simbicon, see
    simbicon3d): every model compiled from it carries the row through which the
    controller, run as MuJoCo's control callback, finds each simulation's state.
    """
    from stepstone.characters.kernel import N_USERDATA

    spec = mujoco.MjSpec.from_string(XML)
    spec.nuserdata = N_USERDATA
    return spec


def torque_limits_nm() -> dict[str, float]:
    """Peak torque per joint class, as the model's actuators clip it (per motor)."""
    return dict(_TORQUE_LIMIT_NM)


def standing_hip_height_m() -> float:
    return _HIP_HEIGHT_M
