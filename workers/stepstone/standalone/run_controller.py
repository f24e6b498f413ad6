#!/usr/bin/env python3
"""Run an exported SIMBICON walking controller in plain MuJoCo (needs only `mujoco` and `numpy`).

This folder holds one walking controller taken out of Stepstone: `controller.json` (the
controller, as data) and the scene it walks in (`scene.mjb`, the exact compiled model, and
`scene.xml`, its readable MJCF). This script is the whole controller: it loads both, starts
the walker where Stepstone's evaluator starts it, runs the controller as MuJoCo's control
callback and prints where the feet land. `--check` compares those footfalls with the ones
Stepstone's own evaluator recorded (in controller.json) and fails past a tolerance.

    pip install mujoco numpy
    python run_controller.py                 # the footfalls
    python run_controller.py --check         # ... compared with Stepstone's (exit 1 past 1 mm)
    python run_controller.py --footfalls 30 --json

SIMBICON (Yin, Loken, van de Panne 2007) in brief
-------------------------------------------------
A walk is a state machine of four states. States 0 and 1 are the right leg's stance (the
left leg swings), 2 and 3 mirror them. State 0 (2) lifts the swing leg and lasts `dwell`
seconds; state 1 (3) brings the swing leg down and ends `dwell` seconds after the swing
foot touches the ground (a touch sensor on the sole reading over `touch_n` newtons). That
touch-down is a footfall. Each state is one row of a table: a target for every joint, the
balance gains `cd` and `cv`, and the dwell.

Every joint is a PD servo, torque = kp (target - angle) - kd (angular velocity), with three
exceptions that make SIMBICON balance:

* the torso (here the pelvis, which the hips carry) is servoed to its target lean in the
  *world* frame, not relative to a parent link;
* the swing hip is servoed so that the swing *thigh* has a world-frame angle, and that angle
  moves with the balance feedback  target = swing_hip + cd d + cv v,  d being the horizontal
  distance from the stance foot (its centre of mass, mid-sole, 5-6 cm ahead of the ankle joint)
  to the centre of mass and v the centre of mass's velocity:
  falling forward, the walker steps further forward;
* no servo drives the stance hip; it takes what the torso needs less what the swing hip
  (and the waist) already apply: tau_stance = -tau_torso - tau_swing - tau_waist. The
  stance leg so keeps the torso upright.

The 3D character does the same in three dimensions: the torso's world orientation (roll,
pitch, yaw) and the swing thigh's (in the heading frame, the pelvis's yaw) are quaternion
PD servos, the balance feedback acts sagittally (cd, cv) and laterally (cd_lat, cv_lat),
the stance hip's rule holds for torque 3-vectors (its twist about the thigh's own axis kept
within `stance_twist_m` times the stance sole's touch force: no more than the sole can hold
against the ground), and in states 1 and 3 the swing leg's targets move from the previous
state's to their own over `blend_3d_s` seconds.

Stepstone adapts a controller to a task by changing some of the table's entries (theta):
the walk starts on the nominal table and switches to the modified one after `n_warm`
footfalls (or, pushing a box, when a hand first touches it) for `n_active` footfalls.

How it runs inside MuJoCo
-------------------------
The controller is installed as `mjcb_control`, which MuJoCo calls inside `mj_step` after
positions and velocities are computed and before actuation: the position and velocity
sensors (centre of mass, foot positions) are those of the state being stepped, and the
touch sensors are those of the previous step (they are computed with the contact forces,
later in the step). Stepstone's compiled controller runs at the same point of the step and
does the same arithmetic in the same order (scalar functions from `math`, i.e. the C
library, as the compiled code calls), so on scene.mjb the footfalls are Stepstone's bit for
bit. scene.xml, whose numbers MuJoCo wrote with 6 significant digits, is a slightly
different scene: walking on contacts amplifies the difference to millimetres or centimetres
over a run.

Only the standard library, numpy and mujoco are used: copy this file into your own code.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import mujoco
import numpy as np

FORMAT = "stepstone.controller/1"
HERE = Path(__file__).resolve().parent
RIGHT, LEFT = 0, 1  # feet; the values of a footfall's "foot" index
SIDES = ("r", "l")


# --- quaternions (w, x, y, z) as tuples; rotations are active

def qmul(a, b):
    """The quaternion product a b."""
    a0, a1, a2, a3 = a
    b0, b1, b2, b3 = b
    return (a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)


def qconj(q):
    return (q[0], -q[1], -q[2], -q[3])


def qrot(q, v):
    """q v q*: the vector v rotated by the unit quaternion q."""
    q0, q1, q2, q3 = q
    x, y, z = v
    tx = 2.0 * (q2 * z - q3 * y)
    ty = 2.0 * (q3 * x - q1 * z)
    tz = 2.0 * (q1 * y - q2 * x)
    return (x + q0 * tx + q2 * tz - q3 * ty,
            y + q0 * ty + q3 * tx - q1 * tz,
            z + q0 * tz + q1 * ty - q2 * tx)


def qerr(d, q):
    """The rotation vector (world frame) that turns orientation q into d, on the shortest arc."""
    e0, e1, e2, e3 = qmul(d, qconj(q))
    if e0 < 0.0:
        e0, e1, e2, e3 = -e0, -e1, -e2, -e3
    s = math.sqrt(e1 * e1 + e2 * e2 + e3 * e3)
    if s < 1e-12:
        return 2.0 * e1, 2.0 * e2, 2.0 * e3
    k = 2.0 * math.atan2(s, e0) / s
    return k * e1, k * e2, k * e3


def heading_roll_pitch(yaw, roll, pitch):
    """R_z(yaw) R_x(roll) R_(-y)(pitch): a heading, then a coronal angle, then a sagittal one
    (about -y, so that a positive pitch swings a thigh forward, as the planar hinges do)."""
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    return qmul((cy * cr, cy * sr, sy * sr, sy * cr), (cp, 0.0, -sp, 0.0))


def yaw_of(q):
    """The heading (rotation about z) of orientation q."""
    p0, p1, p2, p3 = q
    return math.atan2(2.0 * (p0 * p3 + p1 * p2), 1.0 - 2.0 * (p2 * p2 + p3 * p3))


def pd(kp, kd, target, q, qd):
    """A PD servo's torque."""
    return kp * (target - q) - kd * qd


# --- where the controller reads and writes, by name in the model

class Addresses:
    """Indices into qpos, qvel, sensordata and ctrl of what the controller uses, found by the
    names the exported scene gives its joints, sensors and motors (a pair is (right, left))."""

    def __init__(self, model: mujoco.MjModel, planar: bool):
        def qpos(joint):
            return int(model.joint(joint).qposadr[0])

        def dof(joint):
            return int(model.joint(joint).dofadr[0])

        def sensor(name, k=0):
            return int(model.sensor(name).adr[0]) + k

        def motor(name):
            return int(model.actuator(name).id)

        def pair(fn, name, *k):
            return tuple(fn(f"{side}_{name}", *k) for side in SIDES)

        self.com_x, self.com_y = sensor("com"), sensor("com", 1)  # the centre of mass (subtree of the pelvis)
        self.com_vx, self.com_vy = sensor("com_vel"), sensor("com_vel", 1)
        self.pelvis_z = sensor("pelvis_pos", 2)
        self.foot_touch = pair(sensor, "foot_touch")  # touch on the sole
        self.hand_touch = pair(sensor, "hand_touch")
        self.foot_x = pair(sensor, "foot_pos")  # the sole's centre: x and z
        self.foot_z = pair(sensor, "foot_pos", 2)
        self.ankle_x = pair(sensor, "ankle_pos")  # the foot body's centre of mass (mid-sole): x and y
        self.ankle_y = pair(sensor, "ankle_pos", 1)
        self.knee_q, self.knee_v, self.knee_c = pair(qpos, "knee"), pair(dof, "knee"), pair(motor, "knee")
        self.ankle_q, self.ankle_v, self.ankle_c = pair(qpos, "ankle"), pair(dof, "ankle"), pair(motor, "ankle")
        self.shoulder_q, self.shoulder_v = pair(qpos, "shoulder"), pair(dof, "shoulder")
        self.shoulder_c = pair(motor, "shoulder")
        self.elbow_q, self.elbow_v, self.elbow_c = pair(qpos, "elbow"), pair(dof, "elbow"), pair(motor, "elbow")
        self.hip_q, self.hip_v = pair(qpos, "hip"), pair(dof, "hip")
        self.waist_q, self.waist_v, self.waist_c = qpos("waist"), dof("waist"), motor("waist")
        if planar:
            # the pelvis slides in x and z and pitches (about -y: positive leans it backwards)
            self.pitch_q, self.pitch_v = qpos("root_pitch"), dof("root_pitch")
            self.hip_c = pair(motor, "hip")
        else:
            # a free joint: position, then the orientation quaternion; its angular velocity
            # (qvel 3..5 after its linear one) is in the pelvis's own frame
            self.root_y = qpos("root") + 1  # the pelvis's y: walking off sideways leaves the course
            self.rot_q, self.rot_v = qpos("root") + 3, dof("root") + 3
            # each ball hip has three motors, torques about the thigh's own x, y, z axes
            self.hip_c = pair(motor, "hip_x")
            self.roll_q, self.roll_v = pair(qpos, "ankle_roll"), pair(dof, "ankle_roll")
            self.roll_c = pair(motor, "ankle_roll")


# --- the controller

class Simbicon:
    """SIMBICON as MuJoCo's control callback: call it with (model, data) once per step.

    It keeps the state machine (state, time in the state, the time of the swing foot's
    touch-down), which table is in use, and the footfalls so far; `stopped` says why it
    stopped ("done" after `footfalls` footfalls, or what went wrong), None while walking."""

    def __init__(self, model: mujoco.MjModel, controller: dict, *, footfalls: int, t_max_s: float):
        self.c = controller["constants"]
        self.planar = controller["kind"] == "planar"
        fields = controller["fields"]
        # each state's row as {field: value}
        self.nominal = [dict(zip(fields, row, strict=True)) for row in controller["tables"]["nominal"]]
        self.modified = [dict(zip(fields, row, strict=True)) for row in controller["tables"]["modified"]]
        sw = controller["switching"]
        self.n_warm, self.n_active = int(sw["n_warm"]), int(sw["n_active"])
        self.invoke_on_hand = bool(sw["invoke_on_hand"])
        self.lose_contact_s = float(controller["stop"]["lose_contact_s"])
        self.t_max_s = float(t_max_s)
        self.want = int(footfalls)
        self.adr = Addresses(model, self.planar)
        self.nu = model.nu

        self.state = int(controller["start"]["fsm_state"])  # 0, 1: right stance; 2, 3: left
        self.t_state = 0.0  # time in the state (s)
        self.t_contact = -1.0  # t_state when the swing foot touched down in this state; -1: not yet
        self.invoked = -1  # the footfall from which the modified table counts; -1: not yet
        self.active = False  # the modified table in use
        self.last_touch = 0.0  # the last time a hand touched something (pushing)
        self.last_time = -1.0
        self.footfalls: list[dict] = []
        self.stopped: str | None = None
        self.error: BaseException | None = None

    # -- MuJoCo's callback

    def __call__(self, model, data) -> None:
        if self.stopped is not None or data.time == self.last_time:
            return  # stopped; or mj_forward at a time already stepped from
        self.last_time = data.time
        try:
            self.step(data)
        except BaseException as err:  # keep it: `run` raises it once mj_step has returned
            self.error, self.stopped = err, "error"

    def step(self, data) -> None:
        """One step: stop rules, torques, then the state machine."""
        c, a = self.c, self.adr
        time = data.time
        q, v, sens = data.qpos.tolist(), data.qvel.tolist(), data.sensordata.tolist()
        s = self.state
        stance = RIGHT if s < 2 else LEFT
        swing = 1 - stance
        table = self.modified if self.active else self.nominal
        row = table[s]

        reason = self.stop_reason(q, v, sens, time)
        if reason:
            self.stopped = reason
            data.ctrl[:] = 0.0
            return

        ctrl = [0.0] * self.nu
        if self.planar:
            self.torques_planar(q, v, sens, ctrl, row, stance)
        else:
            w, prev = 1.0, row
            if (s == 1 or s == 3) and c["blend_3d_s"] > 0.0:  # blend the swing leg in from the previous state
                prev = table[s - 1]
                w = min(1.0, self.t_state / c["blend_3d_s"])
            self.torques_3d(q, v, sens, ctrl, row, prev, w, stance)
        data.ctrl[:] = ctrl

        # pushing: the modified controller takes over when a hand first touches the box
        hand = sens[a.hand_touch[RIGHT]] + sens[a.hand_touch[LEFT]]
        if hand > c["touch_n"]:
            self.last_touch = time
        k = len(self.footfalls)
        if self.invoked < 0 and self.invoke_on_hand and hand > c["touch_n"]:
            self.invoked = k + 1  # scored footfalls count from the next one
            self.active = True

        # the state machine
        self.t_state += c["fsm_dt_s"]
        if s == 0 or s == 2:  # lift the swing leg for `dwell` seconds
            if self.t_state >= row["dwell"]:
                self.next_state(s + 1)
            return
        if self.t_contact < 0.0 and sens[a.foot_touch[swing]] > c["touch_n"]:
            self.t_contact = self.t_state
            self.footfall(time, sens, swing, stance)
            if self.stopped:
                return
        if self.t_contact >= 0.0 and self.t_state - self.t_contact >= row["dwell"]:
            self.next_state((s + 1) % 4)  # `dwell` seconds after touch-down: the other leg's turn

    def next_state(self, s: int) -> None:
        self.state = s
        self.t_state = 0.0
        self.t_contact = -1.0

    def footfall(self, time, sens, swing, stance) -> None:
        """The swing foot touched down: record it, and switch tables as the task says."""
        a = self.adr
        x, z = sens[a.foot_x[swing]], sens[a.foot_z[swing]]
        self.footfalls.append({"foot": "left" if swing == LEFT else "right", "x_m": x, "z_m": z, "t_s": time})
        k = len(self.footfalls) - 1
        if x - sens[a.foot_x[stance]] < self.c["backward_step_m"]:
            self.stopped = "stalled (stepped backwards)"
            return
        if self.invoked < 0 and not self.invoke_on_hand and k + 1 >= self.n_warm:
            self.invoked = k + 1  # the nominal walk's n_warm footfalls are done
            self.active = True
        if self.invoked >= 0 and k + 1 - self.invoked >= self.n_active:
            self.active = False  # back to the nominal table
        if len(self.footfalls) >= self.want:
            self.stopped = "done"

    def stop_reason(self, q, v, sens, time) -> str | None:
        """Why the walk stops here (fell, diverged, stalled, ...), or None."""
        c, a = self.c, self.adr
        if not all(math.isfinite(x) and abs(x) <= c["max_qvel"] for x in v):
            return "diverged"
        if sens[a.pelvis_z] - min(sens[a.foot_z[RIGHT]], sens[a.foot_z[LEFT]]) < c["fell_pelvis_above_foot_m"]:
            return "fell"
        if self.planar:
            if abs(q[a.pitch_q]) > c["fell_tilt_rad"]:
                return "fell"
        else:
            p = q[a.rot_q:a.rot_q + 4]
            up_z = 1.0 - 2.0 * (p[1] * p[1] + p[2] * p[2])  # the pelvis's up axis, z component
            if up_z < c["fell_tilt_cos"] or abs(yaw_of(p)) > c["fell_heading_rad"]:
                return "fell"
            if abs(q[a.root_y]) > c["left_course_y_m"]:
                return "left the course"
        if self.t_state > c["stall_state_s"]:
            return "stalled"
        if time > self.t_max_s:
            return "timed out"
        if self.lose_contact_s > 0 and self.invoked >= 0 and time - self.last_touch > self.lose_contact_s:
            return "lost the box"
        return None

    # -- torques

    def arms_knees_ankles(self, q, v, ctrl, row, stance, swing_knee, swing_ankle):
        """Local PD servos: knees, ankles (pitch), shoulders and elbows."""
        c, a = self.c, self.adr
        swing = 1 - stance
        kp, kd = c["kp"], c["kd"]
        ctrl[a.knee_c[swing]] = pd(kp, kd, swing_knee, q[a.knee_q[swing]], v[a.knee_v[swing]])
        ctrl[a.knee_c[stance]] = pd(kp, kd, row["stance_knee"], q[a.knee_q[stance]], v[a.knee_v[stance]])
        ctrl[a.ankle_c[swing]] = pd(kp, kd, swing_ankle, q[a.ankle_q[swing]], v[a.ankle_v[swing]])
        ctrl[a.ankle_c[stance]] = pd(kp, kd, row["stance_ankle"], q[a.ankle_q[stance]], v[a.ankle_v[stance]])
        for side in (RIGHT, LEFT):
            ctrl[a.shoulder_c[side]] = pd(c["kp_arm"], c["kd_arm"], row["shoulder"], q[a.shoulder_q[side]],
                                          v[a.shoulder_v[side]])
            ctrl[a.elbow_c[side]] = pd(c["kp_arm"], c["kd_arm"], row["elbow"], q[a.elbow_q[side]],
                                       v[a.elbow_v[side]])

    def torques_planar(self, q, v, sens, ctrl, row, stance):
        """Planar SIMBICON: every hinge turns about -y (hip flexion +, knee flexion -)."""
        c, a = self.c, self.adr
        swing = 1 - stance
        self.arms_knees_ankles(q, v, ctrl, row, stance, row["swing_knee"], row["swing_ankle"])
        tau_waist = pd(c["kp"], c["kd"], row["waist"], q[a.waist_q], v[a.waist_v])
        ctrl[a.waist_c] = tau_waist
        phi, dphi = q[a.pitch_q], v[a.pitch_v]  # the pelvis's world pitch
        d = sens[a.com_x] - sens[a.ankle_x[stance]]  # the centre of mass ahead of the stance foot
        target = row["swing_hip"] + row["cd"] * d + row["cv"] * sens[a.com_vx]  # the swing thigh, world frame
        tau_swing = pd(c["kp"], c["kd"], target, phi + q[a.hip_q[swing]], dphi + v[a.hip_v[swing]])
        tau_torso = pd(c["kp_torso"], c["kd_torso"], row["torso"], phi, dphi)
        ctrl[a.hip_c[swing]] = tau_swing
        ctrl[a.hip_c[stance]] = -tau_torso - tau_swing - tau_waist

    def torques_3d(self, q, v, sens, ctrl, row, prev, w, stance):
        """3D SIMBICON. The swing leg's targets are `prev`'s blended into `row`'s with weight w."""
        c, a = self.c, self.adr
        swing = 1 - stance
        swing_hip = prev["swing_hip"] + w * (row["swing_hip"] - prev["swing_hip"])
        swing_knee = prev["swing_knee"] + w * (row["swing_knee"] - prev["swing_knee"])
        swing_ankle = prev["swing_ankle"] + w * (row["swing_ankle"] - prev["swing_ankle"])
        sgn_sw = 1.0 if swing == LEFT else -1.0  # +y is the left side: lateral fields mirror by side
        pelvis = tuple(q[a.rot_q:a.rot_q + 4])
        w_pelvis = qrot(pelvis, v[a.rot_v:a.rot_v + 3])  # the pelvis's angular velocity, world frame
        yaw = yaw_of(pelvis)
        cyaw, syaw = math.cos(yaw), math.sin(yaw)

        # local PD: knees, ankles, ankle rolls, waist, arms
        self.arms_knees_ankles(q, v, ctrl, row, stance, swing_knee, swing_ankle)
        ctrl[a.roll_c[swing]] = pd(c["kp"], c["kd"], 0.0, q[a.roll_q[swing]], v[a.roll_v[swing]])
        # a soft stance roll, so that the sole lies flat; inversion raises the outer edge
        ctrl[a.roll_c[stance]] = pd(c["kp_stance_roll"], c["kd_stance_roll"], -sgn_sw * row["stance_ankle_lat"],
                                    q[a.roll_q[stance]], v[a.roll_v[stance]])
        tau_waist = pd(c["kp"], c["kd"], row["waist"], q[a.waist_q], v[a.waist_v])
        ctrl[a.waist_c] = tau_waist

        # the torso (pelvis) in the world frame: heading +x, leaning `torso` and `torso_lat`
        ex, ey, ez = qerr(heading_roll_pitch(0.0, sgn_sw * row["torso_lat"], row["torso"]), pelvis)
        ttx = c["kp_torso"] * ex - c["kd_torso"] * w_pelvis[0]
        tty = c["kp_torso"] * ey - c["kd_torso"] * w_pelvis[1]
        ttz = c["kp_torso"] * ez - c["kd_torso"] * w_pelvis[2]

        # the swing thigh in the heading frame, with sagittal and lateral balance feedback
        dx, dy = sens[a.com_x] - sens[a.ankle_x[stance]], sens[a.com_y] - sens[a.ankle_y[stance]]
        vx, vy = sens[a.com_vx], sens[a.com_vy]
        d_fwd, d_lat = cyaw * dx + syaw * dy, cyaw * dy - syaw * dx
        v_fwd, v_lat = cyaw * vx + syaw * vy, cyaw * vy - syaw * vx
        pitch = swing_hip + row["cd"] * d_fwd + row["cv"] * v_fwd
        roll = sgn_sw * row["swing_hip_lat"] + row["cd_lat"] * d_lat + row["cv_lat"] * v_lat
        hq, hv = a.hip_q[swing], a.hip_v[swing]
        thigh = qmul(pelvis, q[hq:hq + 4])  # the swing thigh's world orientation
        w_hip = qrot(thigh, v[hv:hv + 3])  # the hip's angular velocity (in the thigh's frame) in the world
        ex, ey, ez = qerr(heading_roll_pitch(yaw, roll, pitch), thigh)
        tsx = c["kp"] * ex - c["kd"] * (w_pelvis[0] + w_hip[0])
        tsy = c["kp"] * ey - c["kd"] * (w_pelvis[1] + w_hip[1])
        tsz = c["kp"] * ez - c["kd"] * (w_pelvis[2] + w_hip[2])
        hc = a.hip_c[swing]
        ctrl[hc], ctrl[hc + 1], ctrl[hc + 2] = qrot(qconj(thigh), (tsx, tsy, tsz))  # in the thigh's frame

        # the stance hip: what the torso needs, less what the swing hip and the waist apply
        wx, wy, wz = qrot(pelvis, (0.0, -tau_waist, 0.0))  # the waist's torque on the chest, world frame
        hq = a.hip_q[stance]
        thigh = qmul(pelvis, q[hq:hq + 4])
        hc = a.hip_c[stance]
        cx, cy, cz = qrot(qconj(thigh), (-ttx - tsx - wx, -tty - tsy - wy, -ttz - tsz - wz))
        # its twist about the thigh's axis no more than the sole holds: stance_twist_m x its touch
        # force (a controller exported before the bound has no stance_twist_m and runs without it)
        if "stance_twist_m" in c:
            twist = c["stance_twist_m"] * sens[a.foot_touch[stance]]
            cz = min(max(cz, -twist), twist)
        ctrl[hc], ctrl[hc + 1], ctrl[hc + 2] = cx, cy, cz


# --- loading and running

def load_controller(path: Path) -> dict:
    controller = json.loads(Path(path).read_text())
    if controller.get("format") != FORMAT:
        raise SystemExit(f"{path}: not a {FORMAT} file (format {controller.get('format')!r})")
    return controller


def load_scene(controller: dict, folder: Path, scene: str | None = None) -> tuple[mujoco.MjModel, str]:
    """The scene: `scene` if given, else the exact compiled model (scene.mjb) where this MuJoCo
    reads it, else the MJCF (scene.xml)."""
    files = controller["scene"]
    if scene is not None:
        path = Path(scene)
        path = path if path.is_absolute() or path.exists() else folder / path
        load = mujoco.MjModel.from_binary_path if path.suffix == ".mjb" else mujoco.MjModel.from_xml_path
        return load(str(path)), path.name
    exact = files.get("exact")
    if exact and (folder / exact).exists() and exact.endswith(".mjb"):
        try:
            return mujoco.MjModel.from_binary_path(str(folder / exact)), exact
        except Exception as err:  # another MuJoCo version's binary
            print(f"{exact} does not load here ({err}); using {files['xml']}", file=sys.stderr)
    return mujoco.MjModel.from_xml_path(str(folder / files["xml"])), files["xml"]


def start_state(model: mujoco.MjModel, controller: dict) -> tuple[np.ndarray, np.ndarray]:
    """qpos and qvel to start from: a footfall of the steady nominal walk (right foot at x = 0).
    The character's entries come first; the rest (a box's joints) are the scene's qpos0."""
    start = controller["start"]
    qpos, qvel = model.qpos0.copy(), np.zeros(model.nv)
    nq, nv = int(start["n_character_qpos"]), int(start["n_character_qvel"])
    if len(start["qpos"]) == model.nq:
        qpos[:] = start["qpos"]
    else:  # an edited scene: the character's part only
        qpos[:nq] = start["qpos"][:nq]
    qvel[:nv] = start["qvel"][:nv]
    return qpos, qvel


def run(model: mujoco.MjModel, controller: dict, *, footfalls: int, t_max_s: float | None = None) -> Simbicon:
    """Walk from the start state until `footfalls` footfalls, a fall or the time limit."""
    if abs(model.opt.timestep - controller["constants"]["fsm_dt_s"]) > 1e-12:
        raise SystemExit(f"the scene's timestep {model.opt.timestep} s is not the controller's "
                         f"{controller['constants']['fsm_dt_s']} s")
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = start_state(model, controller)
    mujoco.mj_forward(model, data)  # the start state's sensors (touch included), before the controller runs
    sim = Simbicon(model, controller, footfalls=footfalls,
                   t_max_s=controller["stop"]["t_max_s"] if t_max_s is None else t_max_s)
    previous = mujoco.get_mjcb_control()
    mujoco.set_mjcb_control(sim)
    try:
        while sim.stopped is None:
            mujoco.mj_step(model, data)
    finally:
        mujoco.set_mjcb_control(previous)
    if sim.error is not None:
        raise sim.error
    return sim


def compare(got: list[dict], want: list[dict], tolerance_m: float) -> dict:
    """Footfall by footfall: the distance in the x-z plane, the time, and the foot."""
    n = min(len(got), len(want))
    pairs = list(zip(got[:n], want[:n], strict=True))
    dist = [math.hypot(g["x_m"] - w["x_m"], g["z_m"] - w["z_m"]) for g, w in pairs]
    dt = [abs(g["t_s"] - w["t_s"]) for g, w in pairs]
    same_feet = all(g["foot"] == w["foot"] for g, w in pairs)
    worst = max(dist, default=0.0)
    return {"ok": len(got) == len(want) and same_feet and worst <= tolerance_m,
            "footfalls": len(got), "expected": len(want), "compared": n, "same_feet": same_feet,
            "max_distance_m": worst, "max_time_difference_s": max(dt, default=0.0), "tolerance_m": tolerance_m,
            "distance_m": dist}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Run an exported Stepstone SIMBICON controller in plain MuJoCo.")
    ap.add_argument("--controller", default=str(HERE / "controller.json"), help="the controller (controller.json)")
    ap.add_argument("--scene", help="the scene to load: scene.mjb (exact) or scene.xml (editable); "
                                    "default: scene.mjb where it loads, else scene.xml")
    ap.add_argument("--footfalls", type=int, help="walk this many footfalls (default: as many as Stepstone's run)")
    ap.add_argument("--check", action="store_true", help="compare with Stepstone's footfalls; exit 1 if they differ")
    ap.add_argument("--tolerance", type=float, default=0.001, help="--check's tolerance per footfall (m, 1 mm)")
    ap.add_argument("--max-time", type=float, help="stop after this simulated time (s)")
    ap.add_argument("--json", action="store_true", help="print JSON")
    args = ap.parse_args(argv)

    path = Path(args.controller)
    controller = load_controller(path)
    model, scene = load_scene(controller, path.resolve().parent, args.scene)
    want = controller.get("footfalls", [])
    n = args.footfalls if args.footfalls is not None else (len(want) or 20)
    t_max = args.max_time
    if t_max is None and args.footfalls is not None and args.footfalls > len(want):
        t_max = controller["stop"]["t_max_s"] + 1.0 * (args.footfalls - len(want))  # a second per extra footfall
    sim = run(model, controller, footfalls=n, t_max_s=t_max)
    report = {"task": controller["task"], "character": controller["character"], "gamma": controller["gamma"],
              "scene": scene, "stopped": sim.stopped, "invoked_at": sim.invoked, "footfalls": sim.footfalls}
    check = compare(sim.footfalls, want, args.tolerance) if args.check else None
    if check is not None:
        report["check"] = check
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"{controller['task']} ({controller['character']}) at gamma {controller['gamma']:g}, "
              f"scene {scene}: {len(sim.footfalls)} footfalls, {sim.stopped}")
        print("  #  foot       x (m)     z (m)    t (s)" + ("   off (mm)" if check else ""))
        for i, f in enumerate(sim.footfalls):
            off = f"   {1000 * check['distance_m'][i]:8.4f}" if check and i < check["compared"] else ""
            print(f"{i:3d}  {f['foot']:5s}  {f['x_m']:9.5f} {f['z_m']:9.5f} {f['t_s']:8.3f}{off}")
        if check is not None:
            print(f"check: {'OK' if check['ok'] else 'FAILED'}: {check['footfalls']} footfalls "
                  f"(Stepstone: {check['expected']}), the farthest {1000 * check['max_distance_m']:.4f} mm off "
                  f"(tolerance {1000 * args.tolerance:g} mm)" + ("" if check["same_feet"] else ", feet differ"))
            ev = controller.get("evaluator", {})
            if ev.get("status") not in (None, "done"):
                print(f"(Stepstone's run ended there: {ev['status']})")
    return 0 if check is None or check["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
