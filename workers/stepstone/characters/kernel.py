"""The controllers' one kernel: SIMBICON for every character, the episode's
bookkeeping, the failure checks, and the single `mjcb_control` that runs them
inside MuJoCo's step.

Everything here is compiled with numba, and all of it lives in this one file
on purpose: numba's on-disk cache (`cache=True`) notices an edit to the file of
the function it caches, never one to a jitted callee or a global in another
module. So the state rows, the step records, the status codes, the FSM fields,
the layouts that index the models and the torques of both characters are
defined here once, and the character modules (`planar_simbicon`, `simbicon3d`)
only describe their character (its table, its start pose, its record).

One time step of one simulation (`_step_one`, 1 ms in the characters' models):
1. failure checks on the state as it is (fell, stalled, left the course,
   diverged; for the 3D character also a heading error and walking off sideways);
2. the character's SIMBICON torques (`_torques_planar`, `_torques_3d`);
3. honest-body checks, the same for every character, from MuJoCo sensors the
   character's model carries (`watch_layout`): the torque each joint carries,
   its motor plus its joint stop (MuJoCo's limit constraint force), low-pass
   filtered over `LOAD_FILTER_S`, must stay within the joint's limit (else
   OVERLOADED); every contact of a non-foot body with the scene, and where the
   legs collide (`tasks.base.Physics.leg_contacts`) with the other leg, is summed
   as an impulse, which past the task's bound fails the run (BRACED), with the
   hands free where the task says so (PUSH); the deepest penetration, the
   vertical impulse an obstacle carries and the legs' push on each other are kept
   for the task's checks;
4. the objective's bookkeeping: footfalls, step lengths, swing height at the
   edge, unwanted contact, slip, which foot landed where and when;
5. the state machine, the invocation of the modifiable controller, and the end
   of the run: after `P_N_TASK` scored footfalls, once `P_N_REGION` of them
   landed in the task's region (`P_REGION_X` on) covering `P_REGION_DX`
   horizontally, the scored window ends; the run goes on `P_N_EXTRA` footfalls
   more (the "walks on" check) and one to settle (the window's last landing is
   held through to the next footfall), then it is DONE.

A perturbed run (`stepstone.perturb`) may also be pushed: `mjcb_control` writes a horizontal force
on the root's x into `qfrc_applied` for a while from a scored footfall (`_push_force`).

A simulation is found through its userdata row (`userdata_rows`): the
character's MAGIC, then the addresses of its rows of the controller's arrays,
which live outside MjData, so that MuJoCo's automatic reset on instability
(which zeroes userdata) loses only the link, never the records.
"""

from __future__ import annotations

import enum

import mujoco
import numba
import numpy as np
from numba import types

from stepstone.characters import mjcb
from stepstone.characters.mjcb import address_of, f64_ptr, i32_ptr, i64_ptr

# --- characters
PLANAR, BIPED3D = 0, 1
MAGIC_PLANAR = 2718281.8284590452
MAGIC_3D = 3141592.653589793

# --- episode status; 0 is running
RUNNING, DONE, FELL, STALLED, LEFT_COURSE, DIVERGED, OVERLOADED, BRACED, TIMED_OUT = range(9)


class Status(enum.IntEnum):
    RUNNING = RUNNING
    DONE = DONE
    FELL = FELL
    STALLED = STALLED
    LEFT_COURSE = LEFT_COURSE
    DIVERGED = DIVERGED
    OVERLOADED = OVERLOADED  # a joint carried more than its limit, stop included
    BRACED = BRACED  # a non-foot body pressed on the scene
    TIMED_OUT = TIMED_OUT  # did not finish the course in time


STATUS_REASON = {DONE: None, FELL: "fell", STALLED: "stalled", LEFT_COURSE: "left the course",
                 DIVERGED: "simulation diverged", OVERLOADED: "a joint was overloaded",
                 BRACED: "a body other than the feet pressed on the scene",
                 TIMED_OUT: "did not finish the course in time"}

# --- per-simulation integer state
# I_LIVE_STEPS counts the physics steps taken while running; I_WINDOW_END is the
# footfall index at which the scored window ended (-1 before); I_REGION_N counts
# scored footfalls in the task's region; I_FAIL_WHAT: the joint or body that failed.
(I_FSM, I_STEPS, I_INVOKED, I_ACTIVE, I_STATUS, I_EDGE_DONE, I_LIVE_STEPS, I_WINDOW_END,
 I_REGION_N, I_FAIL_WHAT) = range(10)
N_ISTATE = 10
# --- per-simulation float state. X_LAST_T: the time of the callback's last update (-1 before).
# X_SLIP_MAX: the stance foot's farthest excursion from where it touched down, this step.
(X_TSTATE, X_TCONTACT, X_TIME, X_STANCE_START_X, X_PREV_SWING_X, X_FAIL_T, X_LAST_TOUCH, X_LAST_T,
 X_STANCE_START_Y, X_STANCE_Y_SET, X_REGION_X0, X_SLIP_MAX, X_STANCE_FOOT) = range(13)
N_XSTATE = 13  # X_STANCE_FOOT: the foot (0 right, 1 left) whose touch-down X_STANCE_START_* holds

# --- per-simulation scene inputs, set by the task
# P_ALONG_SLOPE: 1 when step lengths count along the ground (an incline), 0 horizontally.
# P_HANDS_FREE: 1 when the hands may touch the scene (pushing the box).
# The push of a perturbed run (stepstone.perturb): P_PUSH_FORCE newtons (signed, +x forward) on the
# root's x degree of freedom for P_PUSH_S seconds from the landing of scored footfall
# P_PUSH_FOOTFALL (0 the first scored one); a force of 0 is no push, and nothing is written then.
(P_EDGE_X, P_ALONG_SLOPE, P_N_WARM, P_N_TASK, P_N_ACTIVE, P_INVOKE_ON_HAND, P_T_MAX, P_LOSE_CONTACT_S,
 P_REGION_X, P_N_REGION, P_REGION_DX, P_N_EXTRA, P_HANDS_FREE, P_MAX_BODY_IMPULSE,
 P_PUSH_FOOTFALL, P_PUSH_FORCE, P_PUSH_S) = range(17)
N_PARAMS = 17

# --- records per footfall, indexed by the footfall's number since the start
# R_FOOT: 0 right, 1 left; R_IMPULSE: non-foot contact impulse with the scene during the step (N s);
# R_SLIP: the stance foot's farthest excursion in the ground plane from its touch-down point during
# the step (a foot sliding back and forth slips, even if it ends where it landed).
MAX_STEPS = 64
R_LEN, R_LAND_X, R_LAND_Z, R_H_EDGE, R_CONTACT, R_SLIP, R_TIME, R_FOOT, R_IMPULSE, R_PEN = range(10)
N_RECORD = 10  # R_PEN: the deepest penetration of any contact of the walker during the step (m)

# --- the run's summary (honest-body measures)
N_BODIES = 10  # the non-foot bodies watched for contact, in BODIES order
MAX_LOADS = 16  # joints whose torque is checked
# S_OBSTACLE: impulse (norm) of the walker's contact with the task's obstacle or prop; S_OBSTACLE_X:
# its horizontal part; S_PROP_HANDS_X: the hands' horizontal part of it
S_MAX_PEN, S_OBSTACLE, S_OBSTACLE_X, S_PROP_HANDS_X = range(4)
S_BODY = 4  # N_BODIES impulses (N s), one per body
S_LOAD_PEAK = S_BODY + N_BODIES  # MAX_LOADS peaks of the filtered joint torque (N m)
S_LOAD_FILT = S_LOAD_PEAK + MAX_LOADS  # the filters' state
S_STOP_PEAK = S_LOAD_FILT + MAX_LOADS  # MAX_LOADS peaks of the filtered stop torque alone
S_STOP_FILT = S_STOP_PEAK + MAX_LOADS
S_LEGS = S_STOP_FILT + MAX_LOADS  # impulse (norm) of the legs on each other (N s; 0 where they cannot touch)
S_FEET = S_LEGS + 1  # impulse (norm) of one foot on the other (N s; part of S_LEGS), counted as bracing
N_SUMMARY = S_FEET + 1
BRACED_FOOT_ON_FOOT = N_BODIES  # I_FAIL_WHAT of a BRACED run whose worst contact was a foot on the other foot

BODIES = ("pelvis", "torso", "r_thigh", "l_thigh", "r_shank", "l_shank", "r_upper_arm", "l_upper_arm",
          "r_forearm", "l_forearm")
HANDS = ("r_forearm", "l_forearm")  # the forearm's capsule ends in the hand

# --- FSM table fields. Angles in rad, gains in rad/m and rad/(m/s), dwell in s. Hip
# targets are world-frame (thigh against vertical); the rest are joint angles.
FIELDS_PLANAR = ("swing_hip", "swing_knee", "swing_ankle", "stance_knee", "stance_ankle", "torso", "waist",
                 "cd", "cv", "dwell", "shoulder", "elbow")
FIELDS_3D = FIELDS_PLANAR + ("swing_hip_lat", "cd_lat", "cv_lat", "torso_lat", "stance_ankle_lat")
N_STATES = 4
_SWING_HIP, _SWING_KNEE, _SWING_ANKLE, _STANCE_KNEE, _STANCE_ANKLE = range(5)
_TORSO, _WAIST, _CD, _CV, _DWELL, _SHOULDER, _ELBOW = range(5, 12)
_SWING_HIP_LAT, _CD_LAT, _CV_LAT, _TORSO_LAT, _STANCE_ANKLE_LAT = range(12, 17)

# --- thresholds
_FELL_PELVIS_ABOVE_FOOT_M = 0.45
_FELL_TILT_RAD = 1.2
_FELL_TILT_COS = float(np.cos(_FELL_TILT_RAD))
_FELL_HEADING_RAD = 0.8
_LEFT_COURSE_Y_M = 1.5
_STALL_STATE_S = 2.0
_BACKWARD_STEP_M = -0.1
_LIFTOFF_GRACE_S = 0.08
_TOUCH_N = 1.0
# The kernel advances its clocks by the stepped model's own timestep (`U_DT`), so a model stepped
# at another one stays the same controller in simulated time (the characters' models step 1 ms,
# a task may run a lighter model, `Task.physics`; see docs/measurements.md#time-step).
# An exported controller carries its scene's as `fsm_dt_s`.
_MAX_QVEL = 200.0
# A joint's torque (motor + stop) is low-pass filtered with this time constant before it is
# compared with the joint's limit: the grace for an impact, the stop taking a landing's
# jolt for a few milliseconds. The nominal walks never touch a stop.
LOAD_FILTER_S = 0.02

# PD gains (N·m/rad, N·m·s/rad), both characters
_KP, _KD = 300.0, 30.0
_KP_TORSO, _KD_TORSO = 1000.0, 100.0
_KP_ARM, _KD_ARM = 100.0, 10.0
_KP_STANCE_ROLL, _KD_STANCE_ROLL = 30.0, 3.0  # the 3D stance ankle's roll
# 3D: states 1 and 3 blend the swing targets in over this time (s); see simbicon3d
BLEND_3D_S = 0.1
# 3D: the stance hip's twist is bounded by this lever arm (m) times the stance sole's touch force
# (about the ground's torsional grip, µ 0.8 x 0.06 m)
_STANCE_TWIST_M = 0.05

# The constants above that the controller's torques, state machine and stop rules use, by name,
# for readers outside the kernel (`stepstone.export` writes them into an exported controller).
# Built from the constants themselves: edit those, never these.
CONTROLLER_CONSTANTS = {
    "kp": _KP, "kd": _KD,  # every PD servo but the ones below (N·m/rad, N·m·s/rad)
    "kp_torso": _KP_TORSO, "kd_torso": _KD_TORSO,  # the torso (pelvis) in the world frame
    "kp_arm": _KP_ARM, "kd_arm": _KD_ARM,  # shoulders and elbows
    "kp_stance_roll": _KP_STANCE_ROLL, "kd_stance_roll": _KD_STANCE_ROLL,  # the 3D stance ankle's roll
    "blend_3d_s": BLEND_3D_S,  # 3D: states 1 and 3 blend the swing leg's targets in over this time
    "stance_twist_m": _STANCE_TWIST_M,  # 3D: the stance hip's twist within this x the sole's touch force
    "touch_n": _TOUCH_N,  # a touch sensor reading above this is contact
    # stop rules: fell, left the course, stalled, stepped backwards, diverged
    "fell_pelvis_above_foot_m": _FELL_PELVIS_ABOVE_FOOT_M, "fell_tilt_rad": _FELL_TILT_RAD,
    "fell_tilt_cos": _FELL_TILT_COS,
    "fell_heading_rad": _FELL_HEADING_RAD, "left_course_y_m": _LEFT_COURSE_Y_M,
    "stall_state_s": _STALL_STATE_S, "backward_step_m": _BACKWARD_STEP_M, "max_qvel": _MAX_QVEL,
}
# The constants only the 3D character's torques read: a planar controller's stamp leaves them out,
# so a change of the 3D controller alone leaves every planar path valid.
CONTROLLER_CONSTANTS_3D_ONLY = ("kp_stance_roll", "kd_stance_roll", "blend_3d_s", "stance_twist_m")
# Each kind's control-law revision: raise a kind's with any change of what the kernel does with θ
# for it that no constant shows (a new term in a torque, a new rule of the state machine), so a
# path adapted under the old law is told apart from one adapted under the new (`controller_stamp`).
CONTROLLER_REVISION = {PLANAR: 1, BIPED3D: 2}  # 3D 2: the stance twist bound


def controller_stamp(kind: int) -> dict:
    """The controller a θ was tuned for, beyond the character's model and the task's physics: the
    control law's revision for this kind (PLANAR or BIPED3D) and the constants it reads. A path
    document carries it (`controller`) and a job records it, so a path is not silently replayed
    under another controller (`tasks.model_mismatch`)."""
    return {"revision": CONTROLLER_REVISION[kind],
            "constants": {k: v for k, v in CONTROLLER_CONSTANTS.items()
                          if kind == BIPED3D or k not in CONTROLLER_CONSTANTS_3D_ONLY}}

# --- the character layouts: model addresses the kernel reads, as one int array.
# Entries 0-17 mean the same for every character: 1 is the root's x (qpos and qvel), 12
# and 13 the sensor addresses of the right and left foot's x (y at +1), 16 and 17 their z.
A_ROOT_ROT, A_ROOT_X, A_PELVIS_Z, A_WAIST_Q, A_COM, A_COM_VEL = range(6)
A_FOOT_TOUCH, A_SHANK_TOUCH, A_HAND_TOUCH = 6, 8, 10  # (r, l) pairs
A_FOOT_X, A_ANKLE_X, A_FOOT_Z = 12, 14, 16
RIGHT, LEFT = 0, 1  # the order within each (r, l) pair; also the values of R_FOOT and X_STANCE_FOOT
VEC_Y, VEC_Z = 1, 2  # y and z after a position's x: in a 3-vector sensor's data, in a free joint's qpos
FREE_ROT = 3  # a free joint's quaternion (qpos) and angular velocity (qvel) start 3 after its x
# planar, from 18: (r, l) pairs of qpos of hip, knee, ankle, shoulder, elbow; then their actuators; waist actuator
PA_HIP, PA_KNEE, PA_ANKLE, PA_SHOULDER, PA_ELBOW = 18, 20, 22, 24, 26
PA_C_HIP, PA_C_KNEE, PA_C_ANKLE, PA_C_SHOULDER, PA_C_ELBOW, PA_C_WAIST = 28, 30, 32, 34, 36, 38
N_ADR_PLANAR = 39
# 3D, from 18
A_WAIST_V = 18
A_HIP_Q, A_HIP_V, A_KNEE_Q, A_KNEE_V = 19, 21, 23, 25
A_ANKLE_Q, A_ANKLE_V, A_ROLL_Q, A_ROLL_V = 27, 29, 31, 33
A_SHOULDER_Q, A_SHOULDER_V, A_ELBOW_Q, A_ELBOW_V = 35, 37, 39, 41
A_C_HIP, A_C_KNEE, A_C_ANKLE, A_C_ROLL, A_C_SHOULDER, A_C_ELBOW = 43, 45, 47, 49, 51, 53
A_C_WAIST, A_ROOT_W = 55, 56
N_ADR_3D = 57
# the watch layout follows the character's: sensors of the honest-body checks
# sensor addresses (-1: none): penetration (found, dist); the walker's net contact force on the
# task's obstacle or prop; the right and left hand's on it
W_PEN, W_OBSTACLE, W_PROP_HAND = 0, 1, 2
W_BODY = 4  # N_BODIES contact-force sensor addresses
W_HAND = W_BODY + N_BODIES  # N_BODIES flags: 1 for a hand
W_N_LOADS = W_HAND + N_BODIES
W_LOAD = W_N_LOADS + 1  # MAX_LOADS rows of (stop sensor adr, first actuator, actuators, limit N m)
W_LOAD_STOP, W_LOAD_ACT, W_LOAD_N_ACT, W_LOAD_LIMIT = range(4)  # the fields of a load row, in that order
N_LOAD_ROW = 4  # a load row's width
W_LEGS = W_LOAD + N_LOAD_ROW * MAX_LOADS  # the legs' net force on each other (tasks.base.add_leg_contacts)
W_FEET = W_LEGS + 1  # the right foot's net force on the left foot (the same)
N_WATCH = W_FEET + 1
PEN_FOUND, PEN_DIST = 0, 1  # the penetration sensor's data (found, dist) from its address


@numba.njit(cache=True, nogil=True, inline="always")
def _pd(kp, kd, target, q, qd):
    return kp * (target - q) - kd * qd


# --- quaternions (w, x, y, z) as tuples, rotations active

@numba.njit(cache=True, nogil=True, inline="always")
def _qmul(a0, a1, a2, a3, b0, b1, b2, b3):
    return (a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)


@numba.njit(cache=True, nogil=True, inline="always")
def _qrot(q0, q1, q2, q3, x, y, z):
    """q v q*: the vector v rotated by the unit quaternion q."""
    tx = 2.0 * (q2 * z - q3 * y)
    ty = 2.0 * (q3 * x - q1 * z)
    tz = 2.0 * (q1 * y - q2 * x)
    return (x + q0 * tx + q2 * tz - q3 * ty,
            y + q0 * ty + q3 * tx - q1 * tz,
            z + q0 * tz + q1 * ty - q2 * tx)


@numba.njit(cache=True, nogil=True, inline="always")
def _qerr(d0, d1, d2, d3, q0, q1, q2, q3):
    """The rotation vector (world frame) that turns q into d, on the shortest arc."""
    e0, e1, e2, e3 = _qmul(d0, d1, d2, d3, q0, -q1, -q2, -q3)
    if e0 < 0.0:
        e0, e1, e2, e3 = -e0, -e1, -e2, -e3
    s = np.sqrt(e1 * e1 + e2 * e2 + e3 * e3)
    if s < 1e-12:
        return 2.0 * e1, 2.0 * e2, 2.0 * e3
    k = 2.0 * np.arctan2(s, e0) / s
    return k * e1, k * e2, k * e3


@numba.njit(cache=True, nogil=True, inline="always")
def _heading_roll_pitch(yaw, roll, pitch):
    """R_z(yaw) R_x(roll) R_(-y)(pitch): heading, then a coronal, then a sagittal angle."""
    cy, sy = np.cos(0.5 * yaw), np.sin(0.5 * yaw)
    cr, sr = np.cos(0.5 * roll), np.sin(0.5 * roll)
    cp, sp = np.cos(0.5 * pitch), np.sin(0.5 * pitch)
    a0, a1, a2, a3 = cy * cr, cy * sr, sy * sr, sy * cr
    return _qmul(a0, a1, a2, a3, cp, 0.0, -sp, 0.0)


# --- torques

@numba.njit(cache=True, nogil=True)
def _torques_planar(qpos, qvel, sens, ctrl, adr, row, stance):
    """Planar SIMBICON: local PD on knees, ankles, waist and arms; the swing hip in
    the world frame with balance feedback; the stance hip by the torso rule."""
    swing = 1 - stance
    q_pitch, q_waist = adr[A_ROOT_ROT], adr[A_WAIST_Q]
    hip, knee, ankle = adr[PA_HIP:PA_HIP + 2], adr[PA_KNEE:PA_KNEE + 2], adr[PA_ANKLE:PA_ANKLE + 2]
    shoulder, elbow = adr[PA_SHOULDER:PA_SHOULDER + 2], adr[PA_ELBOW:PA_ELBOW + 2]
    c_hip, c_knee = adr[PA_C_HIP:PA_C_HIP + 2], adr[PA_C_KNEE:PA_C_KNEE + 2]
    c_ankle, c_shoulder = adr[PA_C_ANKLE:PA_C_ANKLE + 2], adr[PA_C_SHOULDER:PA_C_SHOULDER + 2]
    c_elbow = adr[PA_C_ELBOW:PA_C_ELBOW + 2]
    ctrl[c_knee[swing]] = _pd(_KP, _KD, row[_SWING_KNEE], qpos[knee[swing]], qvel[knee[swing]])
    ctrl[c_ankle[swing]] = _pd(_KP, _KD, row[_SWING_ANKLE], qpos[ankle[swing]], qvel[ankle[swing]])
    ctrl[c_knee[stance]] = _pd(_KP, _KD, row[_STANCE_KNEE], qpos[knee[stance]], qvel[knee[stance]])
    ctrl[c_ankle[stance]] = _pd(_KP, _KD, row[_STANCE_ANKLE], qpos[ankle[stance]], qvel[ankle[stance]])
    tau_waist = _pd(_KP, _KD, row[_WAIST], qpos[q_waist], qvel[q_waist])
    ctrl[adr[PA_C_WAIST]] = tau_waist
    for side in range(2):
        ctrl[c_shoulder[side]] = _pd(_KP_ARM, _KD_ARM, row[_SHOULDER], qpos[shoulder[side]], qvel[shoulder[side]])
        ctrl[c_elbow[side]] = _pd(_KP_ARM, _KD_ARM, row[_ELBOW], qpos[elbow[side]], qvel[elbow[side]])
    phi = qpos[q_pitch]
    dphi = qvel[q_pitch]
    d = sens[adr[A_COM]] - sens[adr[A_ANKLE_X + stance]]
    target = row[_SWING_HIP] + row[_CD] * d + row[_CV] * sens[adr[A_COM_VEL]]
    tau_swing = _pd(_KP, _KD, target, phi + qpos[hip[swing]], dphi + qvel[hip[swing]])
    tau_torso = _pd(_KP_TORSO, _KD_TORSO, row[_TORSO], phi, dphi)
    ctrl[c_hip[swing]] = tau_swing
    ctrl[c_hip[stance]] = -tau_torso - tau_swing - tau_waist


@numba.njit(cache=True, nogil=True)
def _torques_3d(qpos, qvel, sens, ctrl, adr, row, prev, w, stance):
    """3D SIMBICON (see simbicon3d). The swing leg's targets are `prev`'s blended
    into `row`'s with weight w (0..1)."""
    swing = 1 - stance
    swing_hip = prev[_SWING_HIP] + w * (row[_SWING_HIP] - prev[_SWING_HIP])
    swing_knee = prev[_SWING_KNEE] + w * (row[_SWING_KNEE] - prev[_SWING_KNEE])
    swing_ankle = prev[_SWING_ANKLE] + w * (row[_SWING_ANKLE] - prev[_SWING_ANKLE])
    sgn_sw = 1.0 if swing == 1 else -1.0  # +y is the left side
    qa = adr[A_ROOT_ROT]
    p0, p1, p2, p3 = qpos[qa], qpos[qa + 1], qpos[qa + 2], qpos[qa + 3]
    wa = adr[A_ROOT_W]
    wpx, wpy, wpz = _qrot(p0, p1, p2, p3, qvel[wa], qvel[wa + 1], qvel[wa + 2])  # pelvis, world
    yaw = np.arctan2(2.0 * (p0 * p3 + p1 * p2), 1.0 - 2.0 * (p2 * p2 + p3 * p3))
    cyaw, syaw = np.cos(yaw), np.sin(yaw)

    # local PD: knees, ankles, waist, arms
    kq, kv, kc = adr[A_KNEE_Q:A_KNEE_Q + 2], adr[A_KNEE_V:A_KNEE_V + 2], adr[A_C_KNEE:A_C_KNEE + 2]
    aq, av, ac = adr[A_ANKLE_Q:A_ANKLE_Q + 2], adr[A_ANKLE_V:A_ANKLE_V + 2], adr[A_C_ANKLE:A_C_ANKLE + 2]
    rq, rv, rc = adr[A_ROLL_Q:A_ROLL_Q + 2], adr[A_ROLL_V:A_ROLL_V + 2], adr[A_C_ROLL:A_C_ROLL + 2]
    ctrl[kc[swing]] = _pd(_KP, _KD, swing_knee, qpos[kq[swing]], qvel[kv[swing]])
    ctrl[kc[stance]] = _pd(_KP, _KD, row[_STANCE_KNEE], qpos[kq[stance]], qvel[kv[stance]])
    ctrl[ac[swing]] = _pd(_KP, _KD, swing_ankle, qpos[aq[swing]], qvel[av[swing]])
    ctrl[ac[stance]] = _pd(_KP, _KD, row[_STANCE_ANKLE], qpos[aq[stance]], qvel[av[stance]])
    ctrl[rc[swing]] = _pd(_KP, _KD, 0.0, qpos[rq[swing]], qvel[rv[swing]])
    # inversion raises the outer edge: +x roll for the left foot, -x for the right; soft, so
    # that the sole lies flat (on an edge or a corner, a foot spins under the hip's yaw torque)
    ctrl[rc[stance]] = _pd(_KP_STANCE_ROLL, _KD_STANCE_ROLL, -sgn_sw * row[_STANCE_ANKLE_LAT],
                           qpos[rq[stance]], qvel[rv[stance]])
    tau_waist = _pd(_KP, _KD, row[_WAIST], qpos[adr[A_WAIST_Q]], qvel[adr[A_WAIST_V]])
    ctrl[adr[A_C_WAIST]] = tau_waist
    for side in range(2):
        ctrl[adr[A_C_SHOULDER + side]] = _pd(_KP_ARM, _KD_ARM, row[_SHOULDER], qpos[adr[A_SHOULDER_Q + side]],
                                             qvel[adr[A_SHOULDER_V + side]])
        ctrl[adr[A_C_ELBOW + side]] = _pd(_KP_ARM, _KD_ARM, row[_ELBOW], qpos[adr[A_ELBOW_Q + side]],
                                          qvel[adr[A_ELBOW_V + side]])

    # the torso in the world frame: heading +x, leaning `torso` and `torso_lat`
    d0, d1, d2, d3 = _heading_roll_pitch(0.0, sgn_sw * row[_TORSO_LAT], row[_TORSO])
    ex, ey, ez = _qerr(d0, d1, d2, d3, p0, p1, p2, p3)
    ttx = _KP_TORSO * ex - _KD_TORSO * wpx
    tty = _KP_TORSO * ey - _KD_TORSO * wpy
    ttz = _KP_TORSO * ez - _KD_TORSO * wpz

    # the swing thigh in the heading frame, with balance feedback
    c = adr[A_COM]
    ankle = adr[A_ANKLE_X + stance]
    dx, dy = sens[c] - sens[ankle], sens[c + VEC_Y] - sens[ankle + VEC_Y]
    v = adr[A_COM_VEL]
    vx, vy = sens[v], sens[v + VEC_Y]
    d_fwd, d_lat = cyaw * dx + syaw * dy, cyaw * dy - syaw * dx
    v_fwd, v_lat = cyaw * vx + syaw * vy, cyaw * vy - syaw * vx
    pitch = swing_hip + row[_CD] * d_fwd + row[_CV] * v_fwd
    roll = sgn_sw * row[_SWING_HIP_LAT] + row[_CD_LAT] * d_lat + row[_CV_LAT] * v_lat
    d0, d1, d2, d3 = _heading_roll_pitch(yaw, roll, pitch)
    hq = adr[A_HIP_Q + swing]
    hv = adr[A_HIP_V + swing]
    t0, t1, t2, t3 = _qmul(p0, p1, p2, p3, qpos[hq], qpos[hq + 1], qpos[hq + 2], qpos[hq + 3])
    hx, hy, hz = _qrot(t0, t1, t2, t3, qvel[hv], qvel[hv + 1], qvel[hv + 2])
    ex, ey, ez = _qerr(d0, d1, d2, d3, t0, t1, t2, t3)
    tsx = _KP * ex - _KD * (wpx + hx)
    tsy = _KP * ey - _KD * (wpy + hy)
    tsz = _KP * ez - _KD * (wpz + hz)
    hc = adr[A_C_HIP + swing]
    ctrl[hc], ctrl[hc + 1], ctrl[hc + 2] = _qrot(t0, -t1, -t2, -t3, tsx, tsy, tsz)  # in the thigh's frame

    # the stance hip: what the torso needs, less what the swing hip and the waist apply
    wx, wy, wz = _qrot(p0, p1, p2, p3, 0.0, -tau_waist, 0.0)  # the waist's torque on the chest
    hq = adr[A_HIP_Q + stance]
    t0, t1, t2, t3 = _qmul(p0, p1, p2, p3, qpos[hq], qpos[hq + 1], qpos[hq + 2], qpos[hq + 3])
    hc = adr[A_C_HIP + stance]
    cx, cy, cz = _qrot(t0, -t1, -t2, -t3, -ttx - tsx - wx, -tty - tsy - wy, -ttz - tsz - wz)
    # its twist (about the thigh's own axis) no more than the sole can hold against the ground:
    # _STANCE_TWIST_M x the sole's touch force; more spins the foot until the hip's stop catches
    # the thigh (docs/measurements.md#stance-twist)
    twist = _STANCE_TWIST_M * sens[adr[A_FOOT_TOUCH + stance]]
    ctrl[hc], ctrl[hc + 1], ctrl[hc + 2] = cx, cy, min(max(cz, -twist), twist)


# --- checks shared by every character

@numba.njit(cache=True, nogil=True)
def _fell(kind, qpos, sens, adr):
    """The character's fall test: status FELL or LEFT_COURSE, RUNNING if it stands."""
    foot_low = min(sens[adr[A_FOOT_Z + RIGHT]], sens[adr[A_FOOT_Z + LEFT]])
    if sens[adr[A_PELVIS_Z]] - foot_low < _FELL_PELVIS_ABOVE_FOOT_M:
        return FELL
    if kind == PLANAR:
        if abs(qpos[adr[A_ROOT_ROT]]) > _FELL_TILT_RAD:
            return FELL
        return RUNNING
    qa = adr[A_ROOT_ROT]
    p0, p1, p2, p3 = qpos[qa], qpos[qa + 1], qpos[qa + 2], qpos[qa + 3]
    up_z = 1.0 - 2.0 * (p1 * p1 + p2 * p2)  # the pelvis's up axis, z component
    yaw = np.arctan2(2.0 * (p0 * p3 + p1 * p2), 1.0 - 2.0 * (p2 * p2 + p3 * p3))
    if up_z < _FELL_TILT_COS or abs(yaw) > _FELL_HEADING_RAD:
        return FELL
    if abs(qpos[adr[A_ROOT_X] + VEC_Y]) > _LEFT_COURSE_Y_M:
        return LEFT_COURSE  # walked off sideways
    return RUNNING


@numba.njit(cache=True, nogil=True)
def _watch(sens, ctrl, adr, w0, par, summ, rec, k, dt):
    """The honest-body measures of one step of `dt` seconds; returns OVERLOADED or BRACED
    (with I_FAIL_WHAT's value) or RUNNING."""
    pen = adr[w0 + W_PEN]
    if pen >= 0 and sens[pen + PEN_FOUND] > 0.0:
        depth = -sens[pen + PEN_DIST]
        if depth > summ[S_MAX_PEN]:
            summ[S_MAX_PEN] = depth
        if k < MAX_STEPS and depth > rec[k, R_PEN]:
            rec[k, R_PEN] = depth
    ob = adr[w0 + W_OBSTACLE]
    if ob >= 0:
        fx, fy, fz = sens[ob], sens[ob + 1], sens[ob + 2]
        summ[S_OBSTACLE] += np.sqrt(fx * fx + fy * fy + fz * fz) * dt
        summ[S_OBSTACLE_X] += abs(fx) * dt
    for h in range(2):
        a = adr[w0 + W_PROP_HAND + h]
        if a >= 0:
            summ[S_PROP_HANDS_X] += abs(sens[a]) * dt
    legs = adr[w0 + W_LEGS]
    if legs >= 0:
        fx, fy, fz = sens[legs], sens[legs + 1], sens[legs + 2]
        summ[S_LEGS] += np.sqrt(fx * fx + fy * fy + fz * fz) * dt
    hands_free = par[P_HANDS_FREE] > 0.0
    braced = 0.0
    worst = -1
    worst_imp = 0.0
    for b in range(N_BODIES):
        a = adr[w0 + W_BODY + b]
        if a < 0:
            continue
        fx, fy, fz = sens[a], sens[a + 1], sens[a + 2]
        imp = np.sqrt(fx * fx + fy * fy + fz * fz) * dt
        summ[S_BODY + b] += imp
        if adr[w0 + W_HAND + b] == 1 and hands_free:
            continue
        if k < MAX_STEPS:
            rec[k, R_IMPULSE] += imp
        braced += summ[S_BODY + b]
        if summ[S_BODY + b] > worst_imp:
            worst_imp = summ[S_BODY + b]
            worst = b
    feet = adr[w0 + W_FEET]
    if feet >= 0:  # a foot standing on the other foot is support from a body that is not the ground
        fx, fy, fz = sens[feet], sens[feet + 1], sens[feet + 2]
        imp = np.sqrt(fx * fx + fy * fy + fz * fz) * dt
        summ[S_FEET] += imp
        if k < MAX_STEPS:
            rec[k, R_IMPULSE] += imp
        braced += summ[S_FEET]
        if summ[S_FEET] > worst_imp:
            worst_imp = summ[S_FEET]
            worst = BRACED_FOOT_ON_FOOT
    if braced > par[P_MAX_BODY_IMPULSE]:
        return BRACED, worst
    alpha = dt / LOAD_FILTER_S
    for j in range(adr[w0 + W_N_LOADS]):
        r = w0 + W_LOAD + N_LOAD_ROW * j
        stop = abs(sens[adr[r + W_LOAD_STOP]])
        limit = float(adr[r + W_LOAD_LIMIT])
        motor = 0.0  # a ball hip's three motors: the norm of the torque they apply together
        for a in range(adr[r + W_LOAD_ACT], adr[r + W_LOAD_ACT] + adr[r + W_LOAD_N_ACT]):
            m = min(abs(ctrl[a]), limit)
            motor += m * m
        motor = np.sqrt(motor)
        summ[S_LOAD_FILT + j] += alpha * (motor + stop - summ[S_LOAD_FILT + j])
        summ[S_STOP_FILT + j] += alpha * (stop - summ[S_STOP_FILT + j])
        summ[S_LOAD_PEAK + j] = max(summ[S_LOAD_PEAK + j], summ[S_LOAD_FILT + j])
        summ[S_STOP_PEAK + j] = max(summ[S_STOP_PEAK + j], summ[S_STOP_FILT + j])
        if summ[S_LOAD_FILT + j] > limit:
            return OVERLOADED, j
    return RUNNING, -1


@numba.njit(cache=True, nogil=True)
def _stop(ist, xs, ctrl, status, time):
    ist[I_STATUS] = status
    xs[X_FAIL_T] = time
    for j in range(ctrl.shape[0]):
        ctrl[j] = 0.0
    return 1


@numba.njit(cache=True, nogil=True)
def _step_one(kind, qpos, qvel, sens, ctrl, time, adr, nominal, modified, par, ist, xs, rec, summ, dt):
    """One simulation's step of `dt` seconds (its model's timestep) for a character of `kind`.

    Returns 1 if the simulation stopped this step, else 0.
    """
    s = ist[I_FSM]
    stance = RIGHT if s < 2 else LEFT  # states 0, 1: right stance; 2, 3: left
    swing = 1 - stance
    table = modified if ist[I_ACTIVE] == 1 else nominal
    row = table[s]
    w0 = N_ADR_PLANAR if kind == PLANAR else N_ADR_3D

    # --- failure checks on the state as it is now
    for j in range(qvel.shape[0]):
        if not np.isfinite(qvel[j]) or abs(qvel[j]) > _MAX_QVEL:
            return _stop(ist, xs, ctrl, DIVERGED, time)
    if time + 1e-9 < xs[X_TIME]:
        return _stop(ist, xs, ctrl, DIVERGED, time)
    status = _fell(kind, qpos, sens, adr)
    if status == RUNNING:
        if xs[X_TSTATE] > _STALL_STATE_S:
            status = STALLED
        elif time > par[P_T_MAX]:
            status = TIMED_OUT
        elif (par[P_LOSE_CONTACT_S] > 0 and ist[I_INVOKED] >= 0
              and time - xs[X_LAST_TOUCH] > par[P_LOSE_CONTACT_S]):
            status = LEFT_COURSE  # lost the prop it was pushing
    if status != RUNNING:
        return _stop(ist, xs, ctrl, status, time)
    xs[X_TIME] = time + dt

    # --- sensors
    touch_sw = sens[adr[A_FOOT_TOUCH + swing]]
    touch_shank = sens[adr[A_SHANK_TOUCH + RIGHT]] + sens[adr[A_SHANK_TOUCH + LEFT]]
    touch_hand = sens[adr[A_HAND_TOUCH + RIGHT]] + sens[adr[A_HAND_TOUCH + LEFT]]
    foot_x_st = sens[adr[A_FOOT_X + stance]]
    foot_x_sw = sens[adr[A_FOOT_X + swing]]
    foot_y_st = sens[adr[A_FOOT_X + stance] + VEC_Y]
    foot_y_sw = sens[adr[A_FOOT_X + swing] + VEC_Y]
    foot_z_sw = sens[adr[A_FOOT_Z + swing]]
    foot_z_st = sens[adr[A_FOOT_Z + stance]]
    if xs[X_STANCE_Y_SET] == 0.0:
        xs[X_STANCE_START_Y] = foot_y_st
        xs[X_STANCE_Y_SET] = 1.0
    k = ist[I_STEPS]
    # the supporting foot (the one that landed last) from its touch-down: also while the state
    # machine still dwells in the old stance after a footfall
    f = np.int64(xs[X_STANCE_FOOT])
    sx = sens[adr[A_FOOT_X + f]] - xs[X_STANCE_START_X]
    sy = sens[adr[A_FOOT_X + f] + VEC_Y] - xs[X_STANCE_START_Y]
    slip = np.sqrt(sx * sx + sy * sy)
    if slip > xs[X_SLIP_MAX]:
        xs[X_SLIP_MAX] = slip

    # --- torques
    if kind == PLANAR:
        _torques_planar(qpos, qvel, sens, ctrl, adr, row, stance)
    else:
        w = 1.0
        prev = row
        if (s == 1 or s == 3) and BLEND_3D_S > 0.0:
            prev = table[s - 1]
            w = min(1.0, xs[X_TSTATE] / BLEND_3D_S)
        _torques_3d(qpos, qvel, sens, ctrl, adr, row, prev, w, stance)

    # --- honest bodies
    status, what = _watch(sens, ctrl, adr, w0, par, summ, rec, k, dt)
    if status != RUNNING:
        ist[I_FAIL_WHAT] = what
        return _stop(ist, xs, ctrl, status, time)

    # --- bookkeeping for the objective
    if k < MAX_STEPS:
        edge = par[P_EDGE_X]
        if ist[I_EDGE_DONE] == 0 and xs[X_PREV_SWING_X] < edge <= foot_x_sw:
            rec[k, R_H_EDGE] = foot_z_sw
            ist[I_EDGE_DONE] = 1
        unwanted = touch_shank > _TOUCH_N
        if (s == 0 or s == 2) and xs[X_TSTATE] > _LIFTOFF_GRACE_S and touch_sw > _TOUCH_N:
            unwanted = True
        if unwanted:
            rec[k, R_CONTACT] += dt
    xs[X_PREV_SWING_X] = foot_x_sw

    # --- invocation of the modifiable controller
    if touch_hand > _TOUCH_N:
        xs[X_LAST_TOUCH] = time
    if ist[I_INVOKED] < 0 and par[P_INVOKE_ON_HAND] > 0 and touch_hand > _TOUCH_N:
        ist[I_INVOKED] = k + 1  # scored steps count from the next footfall
        ist[I_ACTIVE] = 1

    # --- state machine
    xs[X_TSTATE] += dt
    if s == 0 or s == 2:
        if xs[X_TSTATE] >= row[_DWELL]:
            ist[I_FSM] = s + 1
            xs[X_TSTATE] = 0.0
            xs[X_TCONTACT] = -1.0
        return 0
    if xs[X_TCONTACT] < 0.0 and touch_sw > _TOUCH_N:
        xs[X_TCONTACT] = xs[X_TSTATE]
        # a footfall: record the step that ends here
        if k >= MAX_STEPS - 1:
            return _stop(ist, xs, ctrl, TIMED_OUT, time)  # no room for its record
        dx = foot_x_sw - foot_x_st
        dz = foot_z_sw - foot_z_st
        rec[k, R_LEN] = np.sqrt(dx * dx + dz * dz) if par[P_ALONG_SLOPE] != 0.0 else dx
        if dx < 0.0:
            rec[k, R_LEN] = -abs(rec[k, R_LEN])
        rec[k, R_LAND_X] = foot_x_sw
        rec[k, R_LAND_Z] = foot_z_sw
        rec[k, R_SLIP] = max(xs[X_SLIP_MAX], slip)
        xs[X_SLIP_MAX] = 0.0
        xs[X_STANCE_FOOT] = swing
        rec[k, R_TIME] = time
        rec[k, R_FOOT] = swing
        xs[X_STANCE_START_X] = foot_x_sw
        xs[X_STANCE_START_Y] = foot_y_sw
        ist[I_STEPS] = k + 1
        ist[I_EDGE_DONE] = 0
        if dx < _BACKWARD_STEP_M:
            return _stop(ist, xs, ctrl, STALLED, time)
        if ist[I_INVOKED] < 0 and par[P_INVOKE_ON_HAND] == 0 and k + 1 >= par[P_N_WARM]:
            ist[I_INVOKED] = k + 1
            ist[I_ACTIVE] = 1
        if ist[I_INVOKED] >= 0:
            scored = k + 1 - ist[I_INVOKED]  # footfalls recorded since the invocation, this one included
            if scored >= 1 and foot_x_sw >= par[P_REGION_X]:
                if ist[I_REGION_N] == 0:
                    xs[X_REGION_X0] = foot_x_sw
                ist[I_REGION_N] += 1
            if scored >= par[P_N_ACTIVE]:
                ist[I_ACTIVE] = 0
            if (ist[I_WINDOW_END] < 0 and scored >= par[P_N_TASK] and ist[I_REGION_N] >= par[P_N_REGION]
                    and (par[P_REGION_DX] <= 0.0
                         or (ist[I_REGION_N] > 0 and foot_x_sw - xs[X_REGION_X0] >= par[P_REGION_DX]))):
                ist[I_WINDOW_END] = k + 1
            # after the window: P_N_EXTRA footfalls more, and one to settle (the window's last
            # landing is held through to the next footfall)
            if ist[I_WINDOW_END] >= 0 and k + 1 - ist[I_WINDOW_END] >= par[P_N_EXTRA] + 1:
                ist[I_STATUS] = DONE
                return 1
    if xs[X_TCONTACT] >= 0.0 and xs[X_TSTATE] - xs[X_TCONTACT] >= row[_DWELL]:
        ist[I_FSM] = (s + 1) % N_STATES
        xs[X_TSTATE] = 0.0
        xs[X_TCONTACT] = -1.0
    return 0


@numba.njit(cache=True, nogil=True)
def _push_force(par, ist, rec, time):
    """The push's force on the root's x at this step: P_PUSH_FORCE from the landing of scored
    footfall P_PUSH_FOOTFALL for P_PUSH_S seconds, while the run runs; 0 before, after and
    once it stopped."""
    if par[P_PUSH_FORCE] == 0.0 or par[P_PUSH_FOOTFALL] < 0.0 or ist[I_INVOKED] < 0 or ist[I_STATUS] != RUNNING:
        return 0.0
    k = ist[I_INVOKED] + np.int64(par[P_PUSH_FOOTFALL])  # that footfall's record
    if k >= ist[I_STEPS] or k >= MAX_STEPS:
        return 0.0  # not landed yet
    t0 = rec[k, R_TIME]
    if t0 <= time < t0 + par[P_PUSH_S]:
        return par[P_PUSH_FORCE]
    return 0.0


@numba.njit(cache=True, nogil=True)
def control_step(kind, ids, qpos, qvel, sens, ctrl, time, adr, nominal, modified,
                 params, istate, xstate, records, summary, dt):
    """Advance controller and bookkeeping by one step for simulations `ids`, from Python
    between mj_step1 and mj_step2 (the warm-up walk of `gait.start_state`).

    Writes torques into ctrl; returns how many simulations stopped this step. The
    evaluators run the same step inside MuJoCo's instead, through `mjcb_control`.
    """
    stopped = 0
    for i in ids:
        stopped += _step_one(kind, qpos[i], qvel[i], sens[i], ctrl[i], time[i], adr, nominal, modified[i],
                             params[i], istate[i], xstate[i], records[i], summary[i], dt)
    return stopped


# --- the controller as MuJoCo's control callback
#
# mjcb_control runs `_step_one` inside mj_step, before actuation, where qpos,
# qvel, time and the position and velocity sensors are those of the state being
# stepped and the acceleration sensors (touch, contact forces, joint-stop
# forces) those of the previous step: what `control_step` sees between
# mj_step1 and mj_step2. A simulation is ours if its model has N_USERDATA
# userdata and its userdata starts with a character's MAGIC, which also says
# which character it is. A stopped simulation is left as it stopped (zero
# torques after a failure). mj_forward also runs the callback: a second call at
# the time of the last update does nothing, so a step's bookkeeping happens once.

_N_WARNING = 7  # mjNWARNING
_WARN_BADQPOS, _WARN_BADQVEL, _WARN_BADQACC = 3, 4, 5  # mjtWarning
_WARN_LASTINFO, _WARN_NUMBER = 0, 1  # the two int fields of an mjWarningStat
_N_WARN_FIELDS = 2
(U_MAGIC, U_ISTATE, U_XSTATE, U_RECORDS, U_PARAMS, U_MODIFIED, U_NOMINAL, U_ADR, U_QLAST,
 U_NQ, U_NV, U_NU, U_NSENS, U_SUMMARY, U_NFIELDS, U_DT) = range(16)
N_USERDATA = U_DT + 1  # the models' nuserdata (each character's make_spec sets it)


@numba.cfunc(types.void(types.voidptr, types.voidptr), cache=True, nogil=True, error_model="numpy")
def mjcb_control(m, d):
    ma = address_of(m)
    da = address_of(d)
    if numba.carray(i64_ptr(ma + mjcb.M_NUSERDATA), 1)[0] != N_USERDATA:
        return
    ud = numba.carray(f64_ptr(numba.carray(i64_ptr(da + mjcb.D_USERDATA), 1)[0]), N_USERDATA)
    if ud[U_MAGIC] == MAGIC_PLANAR:
        kind = PLANAR
        n_adr = N_ADR_PLANAR + N_WATCH
    elif ud[U_MAGIC] == MAGIC_3D:
        kind = BIPED3D
        n_adr = N_ADR_3D + N_WATCH
    else:
        return
    ist = numba.carray(i64_ptr(np.int64(ud[U_ISTATE])), N_ISTATE)
    if ist[I_STATUS] != RUNNING:
        return
    xs = numba.carray(f64_ptr(np.int64(ud[U_XSTATE])), N_XSTATE)
    time = numba.carray(f64_ptr(da + mjcb.D_TIME), 1)[0]
    if time == xs[X_LAST_T]:
        return  # mj_forward at a time already stepped from
    nq, nv, nu, nsens = np.int64(ud[U_NQ]), np.int64(ud[U_NV]), np.int64(ud[U_NU]), np.int64(ud[U_NSENS])
    n_fields = np.int64(ud[U_NFIELDS])
    qpos = numba.carray(f64_ptr(numba.carray(i64_ptr(da + mjcb.D_QPOS), 1)[0]), nq)
    qvel = numba.carray(f64_ptr(numba.carray(i64_ptr(da + mjcb.D_QVEL), 1)[0]), nv)
    ctrl = numba.carray(f64_ptr(numba.carray(i64_ptr(da + mjcb.D_CTRL), 1)[0]), nu)
    sens = numba.carray(f64_ptr(numba.carray(i64_ptr(da + mjcb.D_SENSORDATA), 1)[0]), nsens)
    adr = numba.carray(i64_ptr(np.int64(ud[U_ADR])), n_adr)
    nominal = numba.carray(f64_ptr(np.int64(ud[U_NOMINAL])), (N_STATES, n_fields))
    modified = numba.carray(f64_ptr(np.int64(ud[U_MODIFIED])), (N_STATES, n_fields))
    par = numba.carray(f64_ptr(np.int64(ud[U_PARAMS])), N_PARAMS)
    rec = numba.carray(f64_ptr(np.int64(ud[U_RECORDS])), (MAX_STEPS, N_RECORD))
    summ = numba.carray(f64_ptr(np.int64(ud[U_SUMMARY])), N_SUMMARY)
    qlast = numba.carray(f64_ptr(np.int64(ud[U_QLAST])), nq)
    stopped = _step_one(kind, qpos, qvel, sens, ctrl, time, adr, nominal, modified, par, ist, xs, rec, summ,
                        ud[U_DT])
    if par[P_PUSH_FORCE] != 0.0:
        # the push, applied in this step (mjcb_control runs before MuJoCo sums the applied forces),
        # zeroed when it ends or the run stops; the root's x is the same qpos and dof address for
        # every character (the planar root_x slide, the 3D free joint's first entry)
        qfrc = numba.carray(f64_ptr(numba.carray(i64_ptr(da + mjcb.D_QFRC_APPLIED), 1)[0]), nv)
        qfrc[adr[A_ROOT_X]] = _push_force(par, ist, rec, time)
    xs[X_LAST_T] = time
    for j in range(nq):
        qlast[j] = qpos[j]
    if not stopped:
        ist[I_LIVE_STEPS] += 1
    elif ist[I_STATUS] == DIVERGED:
        # it goes on, uncontrolled, to the end of the batch's call, where MuJoCo may
        # reset it (bad qpos, qvel or qacc): count those warnings as raised, so that
        # MuJoCo does not print them for a simulation already failed
        warning = numba.carray(i32_ptr(da + mjcb.D_WARNING), (_N_WARNING, _N_WARN_FIELDS))
        for w in (_WARN_BADQPOS, _WARN_BADQVEL, _WARN_BADQACC):
            if warning[w, _WARN_NUMBER] == 0:
                warning[w, _WARN_NUMBER] = 1


@numba.njit(cache=True)
def _compiled_offsets():
    """The struct offsets `mjcb_control` was compiled with (numba's cache does not see mjcb.py)."""
    return (mjcb.D_WARNING, mjcb.D_TIME, mjcb.D_QPOS, mjcb.D_QVEL, mjcb.D_CTRL, mjcb.D_QFRC_APPLIED,
            mjcb.D_USERDATA, mjcb.D_SENSORDATA, mjcb.M_NUSERDATA, _N_WARNING, _WARN_BADQPOS, _WARN_BADQVEL,
            _WARN_BADQACC)


def callback_address() -> int:
    """The address of `mjcb_control` (every character's), after checking it was compiled
    with the current struct offsets."""
    if _compiled_offsets() != mjcb.current_offsets():
        raise RuntimeError("the kernel's numba cache predates mjcb.py's struct offsets: delete "
                           "stepstone/characters/__pycache__ and run again")
    return mjcb_control.address


MAGIC = {PLANAR: MAGIC_PLANAR, BIPED3D: MAGIC_3D}
N_ADR = {PLANAR: N_ADR_PLANAR, BIPED3D: N_ADR_3D}
N_FIELDS = {PLANAR: len(FIELDS_PLANAR), BIPED3D: len(FIELDS_3D)}


def controller_arrays(n: int, *, stance_x: float, swing_x: float):
    """Fresh state rows for n simulations: (istate, xstate, records, summary)."""
    ist = np.zeros((n, N_ISTATE), np.int64)
    ist[:, I_INVOKED] = -1
    ist[:, I_WINDOW_END] = -1
    ist[:, I_FAIL_WHAT] = -1
    xs = np.zeros((n, N_XSTATE))
    xs[:, X_TCONTACT] = -1.0
    xs[:, X_STANCE_START_X] = stance_x
    xs[:, X_PREV_SWING_X] = swing_x
    xs[:, X_LAST_T] = -1.0
    return ist, xs, empty_records(n), np.zeros((n, N_SUMMARY))


def empty_records(n: int) -> np.ndarray:
    rec = np.zeros((n, MAX_STEPS, N_RECORD))
    rec[:, :, R_H_EDGE] = np.nan
    return rec


def open_ended_params(n: int, *, t_max_s: float = 1e9) -> np.ndarray:
    """Scene inputs for a plain walk: no edge, flat ground, never invoked."""
    params = np.zeros((n, N_PARAMS))
    params[:, P_EDGE_X] = 1e9
    params[:, P_N_WARM] = 1e9
    params[:, P_N_TASK] = 1e9
    params[:, P_N_ACTIVE] = 1e9
    params[:, P_T_MAX] = t_max_s
    params[:, P_REGION_X] = -1e9
    params[:, P_MAX_BODY_IMPULSE] = 1e9
    params[:, P_PUSH_FOOTFALL] = -1.0  # no push
    return params


def userdata_rows(kind: int, model, istate, xstate, records, params, modified, nominal, adr, qlast,
                  summary) -> np.ndarray:
    """The userdata rows (n, N_USERDATA) that hand simulation i's rows of these arrays to
    `mjcb_control`. The arrays must stay alive, C-contiguous and unmoved while the
    simulations step."""
    n = len(istate)
    n_fields = N_FIELDS[kind]
    checks = ((istate, np.int64, (n, N_ISTATE)), (xstate, np.float64, (n, N_XSTATE)),
              (records, np.float64, (n, MAX_STEPS, N_RECORD)), (params, np.float64, (n, N_PARAMS)),
              (modified, np.float64, (n, N_STATES, n_fields)), (nominal, np.float64, (N_STATES, n_fields)),
              (adr, np.int64, (N_ADR[kind] + N_WATCH,)), (qlast, np.float64, (n, model.nq)),
              (summary, np.float64, (n, N_SUMMARY)))
    for a, dtype, shape in checks:
        if a.dtype != dtype or a.shape != shape or not a.flags.c_contiguous:
            raise ValueError(f"controller array {a.dtype}{a.shape} is not C-contiguous {np.dtype(dtype)}{shape}")
    if model.nuserdata != N_USERDATA:
        raise ValueError(f"the model has nuserdata {model.nuserdata}, the controller needs {N_USERDATA}")
    if model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_ACTUATION:
        raise ValueError("the model disables actuation, and with it mjcb_control: the controller would never run")
    rows = np.zeros((n, N_USERDATA))
    i = np.arange(n)

    def each(a):  # the address of each simulation's row
        return a.ctypes.data + i * a.strides[0]

    rows[:, U_MAGIC] = MAGIC[kind]
    rows[:, U_ISTATE] = each(istate)
    rows[:, U_XSTATE] = each(xstate)
    rows[:, U_RECORDS] = each(records)
    rows[:, U_PARAMS] = each(params)
    rows[:, U_MODIFIED] = each(modified)
    rows[:, U_NOMINAL] = nominal.ctypes.data
    rows[:, U_ADR] = adr.ctypes.data
    rows[:, U_QLAST] = each(qlast)
    rows[:, U_NQ] = model.nq
    rows[:, U_NV] = model.nv
    rows[:, U_NU] = model.nu
    rows[:, U_NSENS] = model.nsensordata
    rows[:, U_SUMMARY] = each(summary)
    rows[:, U_NFIELDS] = n_fields
    rows[:, U_DT] = model.opt.timestep
    assert rows.max() < 2.0**53  # addresses are exact as float64
    return rows


# --- layouts (Python): model addresses by name

def _finder(model):
    def joint(name):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)

    def jq(name):
        return int(model.jnt_qposadr[joint(name)])

    def jv(name):
        return int(model.jnt_dofadr[joint(name)])

    def sa(name, k=0):
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
        return int(model.sensor_adr[sid]) + k if sid >= 0 else -1

    def act(name):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)

    return jq, jv, sa, act


def _common(model, root_rot: int, root_x: int) -> list[int]:
    jq, _, sa, _ = _finder(model)
    return [root_rot, root_x, sa("pelvis_pos", VEC_Z),
            jq("waist"), sa("com"), sa("com_vel"),
            sa("r_foot_touch"), sa("l_foot_touch"), sa("r_shank_touch"), sa("l_shank_touch"),
            sa("r_hand_touch"), sa("l_hand_touch"),
            sa("r_foot_pos"), sa("l_foot_pos"), sa("r_ankle_pos"), sa("l_ankle_pos"),
            sa("r_foot_pos", VEC_Z), sa("l_foot_pos", VEC_Z)]


# joint-stop sensors and torque-checked joints: "lim_<joint>" (see characters.sensors_xml)
STOP_SENSOR_PREFIX = "lim_"
CONTACT_SENSOR_PREFIX = "touch_"
PENETRATION_SENSOR = "penetration"
OBSTACLE_SENSOR = "obstacle_load"  # the walker (subtree) on the task's obstacle or prop geom
PROP_HAND_SENSOR = "prop_hand_"  # + r / l: a hand (forearm) on the prop
LEGS_SENSOR = "legs_load"  # the right leg (subtree) on the left one, where the legs collide
FEET_SENSOR = "feet_load"  # the right foot on the left foot, where the legs collide
LEG_SEGMENTS = ("thigh", "shank", "foot")  # a 3D leg's geoms that meet the other leg's, where they collide
_TRN_TARGET = 0  # actuator_trnid's column of the transmission's target (the joint)
_RANGE_HI = 1  # actuator_ctrlrange's column of the upper bound


def load_joints(model) -> list[str]:
    """The joints whose torque is checked, in the order of the watch layout's rows."""
    out = []
    for i in range(model.nsensor):
        name = model.sensor(i).name
        if name.startswith(STOP_SENSOR_PREFIX):
            out.append(name[len(STOP_SENSOR_PREFIX):])
    return out


def watch_layout(model) -> list[int]:
    """The honest-body sensors of a model (the same scheme for every character)."""
    _, _, sa, _ = _finder(model)
    watch = [sa(PENETRATION_SENSOR), sa(OBSTACLE_SENSOR), sa(PROP_HAND_SENSOR + "r"), sa(PROP_HAND_SENSOR + "l")]
    watch += [sa(CONTACT_SENSOR_PREFIX + b) for b in BODIES]
    watch += [1 if b in HANDS else 0 for b in BODIES]
    joints = load_joints(model)
    if len(joints) > MAX_LOADS:
        raise ValueError(f"{len(joints)} torque-checked joints, the kernel holds {MAX_LOADS}")
    watch.append(len(joints))
    for name in joints:
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        acts = [a for a in range(model.nu) if model.actuator_trnid[a, _TRN_TARGET] == j
                and model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT]
        if not acts or acts != list(range(acts[0], acts[0] + len(acts))):
            raise ValueError(f"joint {name} needs consecutive motors")
        limit = model.actuator_ctrlrange[acts[0], _RANGE_HI]
        assert float(limit).is_integer()
        watch += [sa(STOP_SENSOR_PREFIX + name), acts[0], len(acts), int(limit)]  # W_LOAD_* order
    watch += [-1, 0, 0, 0] * (MAX_LOADS - len(joints))  # no stop sensor, no actuators
    watch += [sa(LEGS_SENSOR), sa(FEET_SENSOR)]
    assert len(watch) == N_WATCH
    return watch


def planar_layout(model) -> np.ndarray:
    """The planar character's addresses (the A_* and PA_* entries), then its watch layout."""
    jq, _, _, act = _finder(model)
    adr = _common(model, jq("root_pitch"), jq("root_x"))
    for joint in ("hip", "knee", "ankle", "shoulder", "elbow"):
        adr += [jq(f"r_{joint}"), jq(f"l_{joint}")]
    for joint in ("hip", "knee", "ankle", "shoulder", "elbow"):
        adr += [act(f"r_{joint}"), act(f"l_{joint}")]
    adr.append(act("waist"))
    # qpos and qvel addresses coincide for the planar character (hinges and slides)
    assert (model.jnt_qposadr == model.jnt_dofadr).all()
    assert len(adr) == N_ADR_PLANAR
    return np.asarray(adr + watch_layout(model), dtype=np.int64)


def layout_3d(model) -> np.ndarray:
    """The 3D character's addresses (the A_* entries), then its watch layout."""
    jq, jv, sa, act = _finder(model)
    assert jq("root") == 0 and jv("root") == 0
    adr = _common(model, jq("root") + FREE_ROT, jq("root")) + [jv("waist")]
    for joint_name in ("hip", "knee", "ankle", "ankle_roll", "shoulder", "elbow"):
        adr += [jq(f"r_{joint_name}"), jq(f"l_{joint_name}"), jv(f"r_{joint_name}"), jv(f"l_{joint_name}")]
    adr += [act("r_hip_x"), act("l_hip_x")]
    for joint_name in ("knee", "ankle", "ankle_roll", "shoulder", "elbow"):
        adr += [act(f"r_{joint_name}"), act(f"l_{joint_name}")]
    adr += [act("waist"), jv("root") + FREE_ROT]
    for side in ("r", "l"):
        assert act(f"{side}_hip_y") == act(f"{side}_hip_x") + 1 and act(f"{side}_hip_z") == act(f"{side}_hip_x") + 2
    assert len(adr) == N_ADR_3D and min(adr) >= 0
    return np.asarray(adr + watch_layout(model), dtype=np.int64)
