"""The planar biped: a 7-link SIMBICON walker with a waist and two-link arms.

Human proportions (70 kg, thigh and shank 0.45 m). Every hinge turns about -y,
so hip flexion is +, knee flexion is -, ankle toe-up is +, and a positive root
pitch tilts the torso backwards. The model is kept as a small MJCF asset; the
task scenes add their terrain and props to it through `mujoco.MjSpec`.
"""

from __future__ import annotations

import mujoco

_TIMESTEP_S = 0.001
_THIGH_M = 0.45
_SHANK_M = 0.45
_ANKLE_HEIGHT_M = 0.07  # ankle joint above the sole
_HIP_HEIGHT_M = _THIGH_M + _SHANK_M + _ANKLE_HEIGHT_M

# Peak joint torques a strong adult produces (N·m), the actuators' ctrlrange.
_TORQUE_LIMIT_NM = {
    "waist": 150.0,
    "hip": 250.0,
    "knee": 250.0,
    "ankle": 120.0,
    "shoulder": 60.0,
    "elbow": 40.0,
}

def _leg(side: str, y: float) -> str:
    return f"""
      <body name="{side}_thigh" pos="0 {y} 0">
        <joint name="{side}_hip" range="-1.8 2.2"/>
        <geom name="{side}_thigh" type="capsule" fromto="0 0 0 0 0 -{_THIGH_M}" size="0.06" mass="7"/>
        <body name="{side}_shank" pos="0 0 -{_THIGH_M}">
          <joint name="{side}_knee" range="-2.6 0.05"/>
          <geom name="{side}_shank" type="capsule" fromto="0 0 -0.04 0 0 -{_SHANK_M - 0.04}" size="0.045" mass="3.5"/>
          <site name="{side}_shank" type="capsule" fromto="0 0 -0.06 0 0 -{_SHANK_M - 0.08}" size="0.06"/>
          <body name="{side}_foot" pos="0 0 -{_SHANK_M}">
            <joint name="{side}_ankle" range="-1 1"/>
            <geom name="{side}_foot" type="box" size="0.11 0.05 0.025" mass="1"
                  pos="0.06 0 -{_ANKLE_HEIGHT_M - 0.025}"/>
            <site name="{side}_foot" type="sphere" pos="0.06 0 -{_ANKLE_HEIGHT_M - 0.025}" size="0.01"/>
            <site name="{side}_heel" pos="-0.03 0 -{_ANKLE_HEIGHT_M - 0.01}" size="0.03 0.06 0.02"/>
            <site name="{side}_toe" pos="0.15 0 -{_ANKLE_HEIGHT_M - 0.01}" size="0.03 0.06 0.02"/>
            <site name="{side}_sole" pos="0.06 0 -{_ANKLE_HEIGHT_M - 0.025}" size="0.12 0.06 0.035"/>
          </body>
        </body>
      </body>"""


def _motors(side: str) -> str:
    out = []
    for joint in ("hip", "knee", "ankle", "shoulder", "elbow"):
        lim = _TORQUE_LIMIT_NM[joint]
        out.append(f'<motor name="{side}_{joint}" joint="{side}_{joint}" ctrlrange="-{lim} {lim}"/>')
    return "\n    ".join(out)


def sensors_xml(load_joints: tuple[str, ...]) -> str:
    """The sensors every character's controller reads: the centre of mass and the pelvis, and
    per side touch on the sole, shank and hand and the positions of foot, ankle and hand; then
    the honest-body sensors (characters.kernel.watch_layout): the deepest penetration of any
    of the character's contacts, the net contact force on each non-foot body, and the torque
    each joint's stop applies (`load_joints`, each checked against its motor's limit)."""
    from stepstone.characters import kernel

    contacts = "".join(
        f'\n    <contact name="{kernel.CONTACT_SENSOR_PREFIX}{b}" body1="{b}" data="force" reduce="netforce"/>'
        for b in kernel.BODIES)
    stops = "".join(f'\n    <jointlimitfrc name="{kernel.STOP_SENSOR_PREFIX}{j}" joint="{j}"/>'
                    for j in load_joints)
    return f"""
    <subtreecom name="com" body="pelvis"/>
    <subtreelinvel name="com_vel" body="pelvis"/>
    <framepos name="pelvis_pos" objtype="body" objname="pelvis"/>
    {"".join(_sensors(side) for side in ("r", "l"))}
    <contact name="{kernel.PENETRATION_SENSOR}" subtree1="pelvis" data="found dist"
             reduce="mindist"/>{contacts}{stops}"""


def _sensors(side: str) -> str:
    # `*_ankle_pos` is a `body` frame sensor, so it reads the foot's centre of mass (MuJoCo's
    # inertial frame, mid-sole: 5-6 cm ahead of the ankle joint), not the joint (`xbody`): the
    # balance feedback's d is measured from it, and the nominal tables were tuned with it.
    return f"""
    <touch name="{side}_foot_touch" site="{side}_sole"/>
    <touch name="{side}_shank_touch" site="{side}_shank"/>
    <touch name="{side}_hand_touch" site="{side}_hand"/>
    <framepos name="{side}_foot_pos" objtype="site" objname="{side}_foot"/>
    <framepos name="{side}_ankle_pos" objtype="body" objname="{side}_foot"/>
    <framepos name="{side}_hand_pos" objtype="site" objname="{side}_hand"/>"""


# The joints whose torque (motor + stop) is checked against the limits above.
LOAD_JOINTS = ("waist", "r_hip", "l_hip", "r_knee", "l_knee", "r_ankle", "l_ankle", "r_shoulder", "l_shoulder",
               "r_elbow", "l_elbow")
# Contact softness: solref time constant 0.005 s, stiffer than MuJoCo's default 0.02, which lets
# the sole sink at heel strikes and on stepping up (see docs/measurements.md#contact-softness).
# Set in the main default, so the scenes' geoms, added through MjSpec, get it too.
CONTACT_SOLREF = "0.005 1"


# Geoms of the character collide with the world only (contype 2, conaffinity 1);
# world geoms use contype 1, conaffinity 2; movable props use 3 / 3.
def _xml() -> str:
    return f"""
<mujoco model="planar_biped">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{_TIMESTEP_S}" integrator="Euler"/>
  <default>
    <joint type="hinge" axis="0 -1 0" armature="0.01" damping="0.5"/>
    <geom contype="2" conaffinity="1" solref="{CONTACT_SOLREF}" friction="0.01 0.005 0.0001" rgba="0.8 0.6 0.4 1"/>
    <site type="box" rgba="0 0 0 0"/>
  </default>
  <worldbody>
    <light pos="0 -3 4" dir="0 1 -1"/>
    <body name="pelvis" pos="0 0 {_HIP_HEIGHT_M + 0.005}">
      <joint name="root_x" type="slide" axis="1 0 0" armature="0" damping="0"/>
      <joint name="root_z" type="slide" axis="0 0 1" armature="0" damping="0"/>
      <joint name="root_pitch" axis="0 -1 0" armature="0" damping="0"/>
      <geom name="pelvis" type="box" size="0.08 0.12 0.08" pos="0 0 0.06" mass="12"/>
      <body name="torso" pos="0 0 0.15">
        <joint name="waist" range="-1 1"/>
        <geom name="torso" type="capsule" fromto="0 0 0.02 0 0 0.40" size="0.11" mass="22"/>
        <geom name="head" type="sphere" pos="0 0 0.58" size="0.10" mass="6"/>
        <body name="r_upper_arm" pos="0 -0.18 0.42">
          <joint name="r_shoulder" range="-3 3"/>
          <geom name="r_upper_arm" type="capsule" fromto="0 0 0 0 0 -0.28" size="0.04" mass="2"/>
          <body name="r_forearm" pos="0 0 -0.29">
            <joint name="r_elbow" range="-2.6 0"/>
            <geom name="r_forearm" type="capsule" fromto="0 0 0 0 0 -0.27" size="0.035" mass="1.5"/>
            <site name="r_hand" type="sphere" pos="0 0 -0.29" size="0.07"/>
          </body>
        </body>
        <body name="l_upper_arm" pos="0 0.18 0.42">
          <joint name="l_shoulder" range="-3 3"/>
          <geom name="l_upper_arm" type="capsule" fromto="0 0 0 0 0 -0.28" size="0.04" mass="2"/>
          <body name="l_forearm" pos="0 0 -0.29">
            <joint name="l_elbow" range="-2.6 0"/>
            <geom name="l_forearm" type="capsule" fromto="0 0 0 0 0 -0.27" size="0.035" mass="1.5"/>
            <site name="l_hand" type="sphere" pos="0 0 -0.29" size="0.07"/>
          </body>
        </body>
      </body>
      {"".join(_leg(side, y) for side, y in (("r", -0.1), ("l", 0.1)))}
    </body>
  </worldbody>
  <actuator>
    <motor name="waist" joint="waist" ctrlrange="-{_TORQUE_LIMIT_NM['waist']} {_TORQUE_LIMIT_NM['waist']}"/>
    {"".join(_motors(side) for side in ("r", "l"))}
  </actuator>
  <sensor>{sensors_xml(LOAD_JOINTS)}
  </sensor>
</mujoco>
"""




XML = _xml()

# Names the SIMBICON controller reads, resolved to addresses in `layout`.
SIDES = ("r", "l")
LEG_JOINTS = ("hip", "knee", "ankle")
ARM_JOINTS = ("shoulder", "elbow")


def make_spec() -> mujoco.MjSpec:
    """A fresh spec of the character alone, for a scene to add terrain to.

    Its userdata is the controller's: every model compiled from it (each task
    scene, the flat ground) carries the row through which the controller, run
    as MuJoCo's control callback, finds each simulation's state.
    """
    from stepstone.characters.kernel import N_USERDATA

    spec = mujoco.MjSpec.from_string(XML)
    spec.nuserdata = N_USERDATA
    return spec


def torque_limits_nm() -> dict[str, float]:
    """Peak torque per joint class, as the model's actuators clip it."""
    return dict(_TORQUE_LIMIT_NM)


def standing_hip_height_m() -> float:
    return _HIP_HEIGHT_M
