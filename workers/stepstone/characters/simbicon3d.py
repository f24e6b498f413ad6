"""3D SIMBICON (Yin, Loken, van de Panne 2007) for the 3D biped (`biped3d`), SPEC §1 and §1b.

The state machine, the episode bookkeeping and the per-simulation state rows
are planar_simbicon's (its I_*, X_*, P_*, R_* indices, status codes and
userdata scheme), so the simulation layer runs this character unchanged; only
the torques, the fall test and the table differ. The bookkeeping in `_step_one`
and the callback's unpacking are copies of planar_simbicon's, on purpose:
numba's on-disk cache (`cache=True`) does not notice when a jitted function in
another module that a cached one calls is edited, so a shared helper would let
one kernel run stale code after a change to the other. A change to the
bookkeeping must be made in both (tests/test_callback.py checks the planar
kernel's records, tests/test_walk3d.py the 3D one's).

Torques. The torso (the pelvis, which the hips carry) is servoed in the world
frame to the heading +x, leaning `torso` in the sagittal plane and `torso_lat`
in the coronal one, stiffly in roll, pitch and yaw. The swing thigh is servoed
to a world orientation in the heading frame (the pelvis's yaw): pitched
`swing_hip` + cd·d + cv·v forward and abducted `swing_hip_lat` + cd_lat·d_lat +
cv_lat·v_lat away from the stance leg, d and v the centre of mass relative to
the stance ankle and its velocity, in the heading frame (quaternion PD on the
shortest arc). The stance hip takes tau_stance = -tau_torso - tau_swing (less
the waist's reaction on the pelvis) as 3-vectors; each ball hip's three motors
get the torque in the thigh's frame. Knees, ankles (pitch and roll), the waist
and the arms are PD-servoed locally.

States 1 and 3 take the swing leg over from states 0 and 2 gradually: its
targets (hip pitch, knee, ankle) move linearly from the previous state's to
their own over `_BLEND_S`. Switched at once, the swing hip's jump from 0.5 to
-0.1 rad (and the knee's from -1.1 to -0.05) loads the stance hip, whose
torque is the swing hip's reaction, and the stance foot slid 1-1.5 cm per step
on sound ground, up to the friction limit on ice (ratio of ground shear to load
0.4-0.6 at that instant, measured with mj_contactForce).

Signs are the planar character's: hip flexion +, knee flexion -, ankle toe-up
+, a positive torso angle tilts the torso backwards (so a forward lean is
negative). Lateral fields are mirrored by side: `swing_hip_lat` > 0 abducts the
swing leg, `torso_lat` > 0 leans the torso towards the stance side,
`stance_ankle_lat` > 0 inverts the stance foot (raises its outer edge).

`mjcb_control` (a numba cfunc) runs `_step_one` inside MuJoCo's step, as the
planar one does; it is told apart from the planar callback by its own MAGIC in
userdata[U_MAGIC], so each callback only runs its own character's simulations.
The stance foot's lateral position at touch-down (for the slip record) lives in
userdata[U_STANCE_Y], a slot the planar scheme leaves free; `control_step`
(the warm-up walk, no userdata) records the slip along x only.
"""

from __future__ import annotations

import mujoco
import numba
import numpy as np
from numba import types

from stepstone.characters import mjcb
from stepstone.characters import planar_simbicon as ps
from stepstone.characters.mjcb import address_of, f64_ptr, i32_ptr, i64_ptr
from stepstone.characters.planar_simbicon import (  # noqa: F401  (the shared scheme, re-exported)
    DIVERGED,
    DONE,
    FELL,
    I_ACTIVE,
    I_EDGE_DONE,
    I_FSM,
    I_INVOKED,
    I_LIVE_STEPS,
    I_STATUS,
    I_STEPS,
    LEFT_COURSE,
    MAX_STEPS,
    N_ISTATE,
    N_PARAMS,
    N_RECORD,
    N_USERDATA,
    N_XSTATE,
    P_ALONG_SLOPE,
    P_EDGE_X,
    P_INVOKE_ON_HAND,
    P_LOSE_CONTACT_S,
    P_N_ACTIVE,
    P_N_TASK,
    P_N_WARM,
    P_T_MAX,
    R_CONTACT,
    R_H_EDGE,
    R_LAND_X,
    R_LAND_Z,
    R_LEN,
    R_SLIP,
    R_TIME,
    RUNNING,
    STALLED,
    STATUS_REASON,
    U_ADR,
    U_ISTATE,
    U_MAGIC,
    U_MODIFIED,
    U_NOMINAL,
    U_NQ,
    U_NSENS,
    U_NU,
    U_NV,
    U_PARAMS,
    U_QLAST,
    U_RECORDS,
    U_XSTATE,
    X_FAIL_T,
    X_LAST_T,
    X_LAST_TOUCH,
    X_PREV_SWING_X,
    X_STANCE_START_X,
    X_TCONTACT,
    X_TIME,
    X_TSTATE,
)

# Per-state fields of the FSM table: planar's, in planar's meaning, then the lateral ones.
# Angles in rad, gains in rad/m and rad/(m/s), dwell in s.
FIELDS = ps.FIELDS + (
    "swing_hip_lat",
    "cd_lat",
    "cv_lat",
    "torso_lat",
    "stance_ankle_lat",
)
F = {name: i for i, name in enumerate(FIELDS)}
N_FIELDS = len(FIELDS)
N_STATES = 4

_SWING_HIP, _SWING_KNEE, _SWING_ANKLE, _STANCE_KNEE, _STANCE_ANKLE = range(5)
_TORSO, _WAIST, _CD, _CV, _DWELL, _SHOULDER, _ELBOW = range(5, 12)
_SWING_HIP_LAT, _CD_LAT, _CV_LAT, _TORSO_LAT, _STANCE_ANKLE_LAT = range(12, 17)


def nominal_table(*, shoulder: float = 0.0, elbow: float = -0.2) -> np.ndarray:
    """The 3D Table-1 walk (SPEC §1b) with a forward torso lean, both stances alike
    (state 1's swing ankle lowered to land the foot flat, see _S1_SWING_ANKLE_RAD)."""
    common = dict(torso=_TORSO_LEAN_RAD, waist=0.0, cd=0.5, cv=0.2, shoulder=shoulder, elbow=elbow,
                  swing_hip_lat=0.0, cd_lat=0.5, cv_lat=0.3, torso_lat=0.0, stance_ankle_lat=0.0)
    s0 = dict(common, swing_hip=0.5, swing_knee=-1.1, swing_ankle=0.6, stance_knee=-0.05,
              stance_ankle=0.0, dwell=0.3)
    s1 = dict(common, swing_hip=-0.1, swing_knee=-0.05, swing_ankle=_S1_SWING_ANKLE_RAD, stance_knee=-0.1,
              stance_ankle=0.0, dwell=0.01)
    table = np.zeros((N_STATES, N_FIELDS))
    for state, row in enumerate((s0, s1, s0, s1)):
        for name, value in row.items():
            table[state, F[name]] = value
    return table


# Forward torso lean: it sets the speed (upright, it walks in place). Measured here with the
# blend below, on flat ground at mu 0.8: -0.08 rad walks 0.54 m/s with 0.25 m steps; -0.15
# walked 0.85 m/s with 0.32 m steps, too fast to push a box (it fell at the 1 kg box) or to
# hold its footing on ice (it fell at mu 0.4).
_TORSO_LEAN_RAD = -0.08
# The swing ankle as the foot comes down (state 1): the 3D ports' 0.15 lands it heel first,
# toe 0.3 rad up, and its centre then rolls 1.3 cm forward onto the sole, which the slip
# record counts; -0.1 lands it nearly flat (slip on flat ground 1.0 cm a step, was 3.2).
_S1_SWING_ANKLE_RAD = -0.1

# PD gains (N·m/rad, N·m·s/rad).
_KP, _KD = 300.0, 30.0
_KP_TORSO, _KD_TORSO = 1000.0, 100.0
_KP_ARM, _KD_ARM = 100.0, 10.0
_KP_STANCE_ROLL, _KD_STANCE_ROLL = 30.0, 3.0  # the stance ankle's roll

_FELL_PELVIS_ABOVE_FOOT_M = 0.45
_FELL_TILT_COS = float(np.cos(1.2))  # the pelvis's up axis more than 1.2 rad from vertical
_FELL_HEADING_RAD = 0.8
_LEFT_COURSE_Y_M = 1.5
_STALL_STATE_S = 2.0
_BACKWARD_STEP_M = -0.1
_LIFTOFF_GRACE_S = 0.08
_TOUCH_N = 1.0
_DT_S = 0.001
_MAX_QVEL = 200.0
_BLEND_S = 0.1  # states 1 and 3 blend the swing targets in over this time (s); 0 switches at once

# 3D's own mark in userdata[U_MAGIC] (planar's is ps.MAGIC), and its extra slots
MAGIC = 3141592.653589793
U_STANCE_Y, U_STANCE_Y_SET = 13, 14
N_ADR = 57  # entries of `layout`

# --- entries of `layout`
A_ROOT_QUAT, A_ROOT_X, A_PELVIS_Z, A_WAIST_Q, A_COM, A_COM_VEL = range(6)
A_FOOT_TOUCH, A_SHANK_TOUCH, A_HAND_TOUCH = 6, 8, 10  # (r, l) pairs
A_FOOT_X, A_ANKLE_X, A_FOOT_Z = 12, 14, 16  # sensor addresses (x; y at +1)
A_WAIST_V = 18
A_HIP_Q, A_HIP_V, A_KNEE_Q, A_KNEE_V = 19, 21, 23, 25
A_ANKLE_Q, A_ANKLE_V, A_ROLL_Q, A_ROLL_V = 27, 29, 31, 33
A_SHOULDER_Q, A_SHOULDER_V, A_ELBOW_Q, A_ELBOW_V = 35, 37, 39, 41
A_C_HIP, A_C_KNEE, A_C_ANKLE, A_C_ROLL, A_C_SHOULDER, A_C_ELBOW = 43, 45, 47, 49, 51, 53
A_C_WAIST, A_ROOT_W = 55, 56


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
    a0, a1, a2, a3 = cy * cr, cy * sr, sy * sr, sy * cr  # (cy, 0, 0, sy) (cr, sr, 0, 0)
    return _qmul(a0, a1, a2, a3, cp, 0.0, -sp, 0.0)


@numba.njit(cache=True, nogil=True, inline="always")
def _pd(kp, kd, target, q, qd):
    return kp * (target - q) - kd * qd


@numba.njit(cache=True, nogil=True)
def _torques(qpos, qvel, sens, ctrl, adr, row, prev, w, stance):
    """The SIMBICON torques into ctrl, for the given stance side (0 right, 1 left).

    The swing leg's targets are `prev`'s blended into `row`'s with weight w (0..1)."""
    swing = 1 - stance
    swing_hip = prev[_SWING_HIP] + w * (row[_SWING_HIP] - prev[_SWING_HIP])
    swing_knee = prev[_SWING_KNEE] + w * (row[_SWING_KNEE] - prev[_SWING_KNEE])
    swing_ankle = prev[_SWING_ANKLE] + w * (row[_SWING_ANKLE] - prev[_SWING_ANKLE])
    sgn_sw = 1.0 if swing == 1 else -1.0  # +y is the left side
    qa = adr[A_ROOT_QUAT]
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
    dx, dy = sens[c] - sens[ankle], sens[c + 1] - sens[ankle + 1]
    v = adr[A_COM_VEL]
    vx, vy = sens[v], sens[v + 1]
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
    ctrl[hc], ctrl[hc + 1], ctrl[hc + 2] = _qrot(t0, -t1, -t2, -t3, -ttx - tsx - wx, -tty - tsy - wy,
                                                 -ttz - tsz - wz)


@numba.njit(cache=True, nogil=True)
def _step_one(qpos, qvel, sens, ctrl, time, adr, nominal, modified, par, ist, xs, rec, ext):
    """One simulation's millisecond: its rows of the arrays of `control_step`.

    `ext` holds (the stance foot's y at touch-down, 1 once set). Returns 1 if
    the simulation stopped this step, else 0.
    """
    s = ist[I_FSM]
    stance = 0 if s < 2 else 1
    swing = 1 - stance
    table = modified if ist[I_ACTIVE] == 1 else nominal
    row = table[s]

    # --- failure checks on the state as it is now
    status = RUNNING
    bad = False
    for j in range(qvel.shape[0]):
        if not np.isfinite(qvel[j]) or abs(qvel[j]) > _MAX_QVEL:
            bad = True
    if bad or time + 1e-9 < xs[X_TIME]:
        status = DIVERGED
    qa = adr[A_ROOT_QUAT]
    p0, p1, p2, p3 = qpos[qa], qpos[qa + 1], qpos[qa + 2], qpos[qa + 3]
    up_z = 1.0 - 2.0 * (p1 * p1 + p2 * p2)  # the pelvis's up axis, z component
    yaw = np.arctan2(2.0 * (p0 * p3 + p1 * p2), 1.0 - 2.0 * (p2 * p2 + p3 * p3))
    foot_z_r = sens[adr[A_FOOT_Z]]
    foot_z_l = sens[adr[A_FOOT_Z + 1]]
    if status == RUNNING:
        if (sens[adr[A_PELVIS_Z]] - min(foot_z_r, foot_z_l) < _FELL_PELVIS_ABOVE_FOOT_M
                or up_z < _FELL_TILT_COS or abs(yaw) > _FELL_HEADING_RAD):
            status = FELL
        elif abs(qpos[adr[A_ROOT_X] + 1]) > _LEFT_COURSE_Y_M:
            status = LEFT_COURSE  # walked off sideways
        elif xs[X_TSTATE] > _STALL_STATE_S or time > par[P_T_MAX]:
            status = STALLED
        elif (par[P_LOSE_CONTACT_S] > 0 and ist[I_INVOKED] >= 0
              and time - xs[X_LAST_TOUCH] > par[P_LOSE_CONTACT_S]):
            status = LEFT_COURSE  # lost the prop it was pushing
    if status != RUNNING:
        ist[I_STATUS] = status
        xs[X_FAIL_T] = time
        for j in range(ctrl.shape[0]):
            ctrl[j] = 0.0
        return 1
    xs[X_TIME] = time + _DT_S

    # --- sensors
    touch_sw = sens[adr[A_FOOT_TOUCH + swing]]
    touch_shank = sens[adr[A_SHANK_TOUCH]] + sens[adr[A_SHANK_TOUCH + 1]]
    touch_hand = sens[adr[A_HAND_TOUCH]] + sens[adr[A_HAND_TOUCH + 1]]
    foot_x_st = sens[adr[A_FOOT_X + stance]]
    foot_x_sw = sens[adr[A_FOOT_X + swing]]
    foot_y_st = sens[adr[A_FOOT_X + stance] + 1]
    foot_y_sw = sens[adr[A_FOOT_X + swing] + 1]
    foot_z_sw = foot_z_l if swing == 1 else foot_z_r
    foot_z_st = foot_z_r if swing == 1 else foot_z_l
    if ext[1] == 0.0:
        ext[0] = foot_y_st
        ext[1] = 1.0
    k = ist[I_STEPS]

    # states 1 and 3 take over the swing leg from states 0 and 2 gradually
    w = 1.0
    prev = row
    if (s == 1 or s == 3) and _BLEND_S > 0.0:
        prev = table[s - 1]
        w = min(1.0, xs[X_TSTATE] / _BLEND_S)
    _torques(qpos, qvel, sens, ctrl, adr, row, prev, w, stance)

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
            rec[k, R_CONTACT] += _DT_S
    xs[X_PREV_SWING_X] = foot_x_sw

    # --- invocation of the modifiable controller
    if touch_hand > _TOUCH_N:
        xs[X_LAST_TOUCH] = time
    if ist[I_INVOKED] < 0 and par[P_INVOKE_ON_HAND] > 0 and touch_hand > _TOUCH_N:
        ist[I_INVOKED] = k + 1  # scored steps count from the next footfall
        ist[I_ACTIVE] = 1

    # --- state machine
    xs[X_TSTATE] += _DT_S
    if s == 0 or s == 2:
        if xs[X_TSTATE] >= row[_DWELL]:
            ist[I_FSM] = s + 1
            xs[X_TSTATE] = 0.0
            xs[X_TCONTACT] = -1.0
    else:
        if xs[X_TCONTACT] < 0.0 and touch_sw > _TOUCH_N:
            xs[X_TCONTACT] = xs[X_TSTATE]
            # a footfall: record the step that ends here
            dx = foot_x_sw - foot_x_st
            if k < MAX_STEPS:
                dz = foot_z_sw - foot_z_st
                rec[k, R_LEN] = np.sqrt(dx * dx + dz * dz) if par[P_ALONG_SLOPE] != 0.0 else dx
                if dx < 0.0:
                    rec[k, R_LEN] = -abs(rec[k, R_LEN])
                rec[k, R_LAND_X] = foot_x_sw
                rec[k, R_LAND_Z] = foot_z_sw
                sx = foot_x_st - xs[X_STANCE_START_X]
                sy = foot_y_st - ext[0]
                rec[k, R_SLIP] = np.sqrt(sx * sx + sy * sy)
                rec[k, R_TIME] = time
            xs[X_STANCE_START_X] = foot_x_sw
            ext[0] = foot_y_sw
            ist[I_STEPS] = k + 1
            ist[I_EDGE_DONE] = 0
            if dx < _BACKWARD_STEP_M:
                ist[I_STATUS] = STALLED
                xs[X_FAIL_T] = time
                return 1
            if ist[I_INVOKED] < 0 and par[P_INVOKE_ON_HAND] == 0 and k + 1 >= par[P_N_WARM]:
                ist[I_INVOKED] = k + 1
                ist[I_ACTIVE] = 1
            if ist[I_INVOKED] >= 0:
                scored = k + 1 - ist[I_INVOKED]
                if scored >= par[P_N_ACTIVE]:
                    ist[I_ACTIVE] = 0
                if scored >= par[P_N_TASK]:
                    ist[I_STATUS] = DONE
                    return 1
        if xs[X_TCONTACT] >= 0.0 and xs[X_TSTATE] - xs[X_TCONTACT] >= row[_DWELL]:
            ist[I_FSM] = (s + 1) % 4
            xs[X_TSTATE] = 0.0
            xs[X_TCONTACT] = -1.0
    return 0


@numba.njit(cache=True, nogil=True)
def control_step(ids, qpos, qvel, sens, ctrl, time, adr, nominal, modified,
                 params, istate, xstate, records):
    """Advance controller and bookkeeping by one step for simulations `ids`.

    Writes torques into ctrl; returns how many simulations stopped this step.
    `adr` holds model addresses (see `layout`). The evaluators run the same
    step inside MuJoCo's instead, through `mjcb_control`. Without userdata to
    keep the stance foot's y, the slip records here are along x only.
    """
    stopped = 0
    ext = np.zeros(2)
    for i in ids:
        ext[1] = 0.0
        stopped += _step_one(qpos[i], qvel[i], sens[i], ctrl[i], time[i], adr, nominal, modified[i],
                             params[i], istate[i], xstate[i], records[i], ext)
    return stopped


# --- the controller as MuJoCo's control callback: planar_simbicon.mjcb_control's
# scheme, with this module's MAGIC, table width and layout.

_N_WARNING = 7  # mjNWARNING
_WARN_BADQPOS, _WARN_BADQVEL, _WARN_BADQACC = 3, 4, 5  # mjtWarning


@numba.cfunc(types.void(types.voidptr, types.voidptr), cache=True, nogil=True, error_model="numpy")
def mjcb_control(m, d):
    ma = address_of(m)
    da = address_of(d)
    if numba.carray(i64_ptr(ma + mjcb.M_NUSERDATA), 1)[0] != N_USERDATA:
        return
    ud = numba.carray(f64_ptr(numba.carray(i64_ptr(da + mjcb.D_USERDATA), 1)[0]), N_USERDATA)
    if ud[U_MAGIC] != MAGIC:
        return
    ist = numba.carray(i64_ptr(np.int64(ud[U_ISTATE])), N_ISTATE)
    if ist[I_STATUS] != RUNNING:
        return
    xs = numba.carray(f64_ptr(np.int64(ud[U_XSTATE])), N_XSTATE)
    time = numba.carray(f64_ptr(da + mjcb.D_TIME), 1)[0]
    if time == xs[X_LAST_T]:
        return  # mj_forward at a time already stepped from
    nq, nv, nu, nsens = np.int64(ud[U_NQ]), np.int64(ud[U_NV]), np.int64(ud[U_NU]), np.int64(ud[U_NSENS])
    qpos = numba.carray(f64_ptr(numba.carray(i64_ptr(da + mjcb.D_QPOS), 1)[0]), nq)
    qvel = numba.carray(f64_ptr(numba.carray(i64_ptr(da + mjcb.D_QVEL), 1)[0]), nv)
    ctrl = numba.carray(f64_ptr(numba.carray(i64_ptr(da + mjcb.D_CTRL), 1)[0]), nu)
    sens = numba.carray(f64_ptr(numba.carray(i64_ptr(da + mjcb.D_SENSORDATA), 1)[0]), nsens)
    adr = numba.carray(i64_ptr(np.int64(ud[U_ADR])), N_ADR)
    nominal = numba.carray(f64_ptr(np.int64(ud[U_NOMINAL])), (N_STATES, N_FIELDS))
    modified = numba.carray(f64_ptr(np.int64(ud[U_MODIFIED])), (N_STATES, N_FIELDS))
    par = numba.carray(f64_ptr(np.int64(ud[U_PARAMS])), N_PARAMS)
    rec = numba.carray(f64_ptr(np.int64(ud[U_RECORDS])), (MAX_STEPS, N_RECORD))
    qlast = numba.carray(f64_ptr(np.int64(ud[U_QLAST])), nq)
    ext = ud[U_STANCE_Y:U_STANCE_Y_SET + 1]
    stopped = _step_one(qpos, qvel, sens, ctrl, time, adr, nominal, modified, par, ist, xs, rec, ext)
    xs[X_LAST_T] = time
    for j in range(nq):
        qlast[j] = qpos[j]
    if not stopped:
        ist[I_LIVE_STEPS] += 1
    elif ist[I_STATUS] == DIVERGED:
        # as planar: count MuJoCo's reset warnings as raised for a simulation already failed
        warning = numba.carray(i32_ptr(da + mjcb.D_WARNING), (_N_WARNING, 2))
        for w in (_WARN_BADQPOS, _WARN_BADQVEL, _WARN_BADQACC):
            if warning[w, 1] == 0:
                warning[w, 1] = 1


@numba.njit(cache=True)
def _compiled_offsets():
    """The struct offsets `mjcb_control` was compiled with (numba's cache does not see mjcb.py)."""
    return (mjcb.D_WARNING, mjcb.D_TIME, mjcb.D_QPOS, mjcb.D_QVEL, mjcb.D_CTRL, mjcb.D_USERDATA,
            mjcb.D_SENSORDATA, mjcb.M_NUSERDATA, _N_WARNING, _WARN_BADQPOS, _WARN_BADQVEL, _WARN_BADQACC)


def callback_address() -> int:
    """The address of `mjcb_control`, after checking it was compiled with the current offsets."""
    if _compiled_offsets() != mjcb.current_offsets():
        raise RuntimeError("simbicon3d's numba cache predates mjcb.py's struct offsets: delete "
                           "stepstone/characters/__pycache__ and run again")
    return mjcb_control.address


def userdata_rows(model, istate, xstate, records, params, modified, nominal, adr, qlast) -> np.ndarray:
    """The userdata rows (n, N_USERDATA) that hand simulation i's rows of these arrays to `mjcb_control`.

    planar_simbicon's rows with this controller's MAGIC. The arrays must stay
    alive, C-contiguous and unmoved while the simulations step.
    """
    rows = ps.checked_userdata_rows(model, istate, xstate, records, params, modified, nominal, adr, qlast,
                                    n_fields=N_FIELDS, n_adr=N_ADR, n_userdata=N_USERDATA)
    rows[:, U_MAGIC] = MAGIC
    rows[:, U_STANCE_Y] = 0.0
    rows[:, U_STANCE_Y_SET] = 0.0
    return rows


_START_SPEED_M_S = 0.6
_START_SWING_HIP_RAD = -0.3  # left hip back


def start_pose(model, data, adr) -> None:
    """Where the warm-up walk from rest starts: moving forward, left hip back."""
    data.qvel[adr[A_ROOT_X]] = _START_SPEED_M_S
    data.qpos[adr[A_ROOT_X] + 2] -= 0.0055  # the right sole on the ground: a foot in the air spins
    h = adr[A_HIP_Q + 1]
    half = 0.5 * _START_SWING_HIP_RAD  # about -y
    data.qpos[h:h + 4] = (np.cos(half), 0.0, -np.sin(half), 0.0)


def layout(model) -> np.ndarray:
    """Model addresses `control_step` reads, as one int array (see the A_* names).

    Entries 1 (the root's x, in qpos and qvel alike) and 12, 13 (the sensor
    addresses of the right and left foot's x) mean what they mean for every
    character: the simulation layer reads them."""

    def joint(name):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)

    def jq(name):
        return int(model.jnt_qposadr[joint(name)])

    def jv(name):
        return int(model.jnt_dofadr[joint(name)])

    def sa(name, k=0):
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
        return int(model.sensor_adr[sid]) + k

    def act(name):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)

    assert jq("root") == 0 and jv("root") == 0
    adr = [jq("root") + 3, jq("root"), sa("pelvis_pos", 2), jq("waist"),
           sa("com"), sa("com_vel"),
           sa("r_foot_touch"), sa("l_foot_touch"), sa("r_shank_touch"), sa("l_shank_touch"),
           sa("r_hand_touch"), sa("l_hand_touch"),
           sa("r_foot_pos"), sa("l_foot_pos"), sa("r_ankle_pos"), sa("l_ankle_pos"),
           sa("r_foot_pos", 2), sa("l_foot_pos", 2), jv("waist")]
    for joint_name in ("hip", "knee", "ankle", "ankle_roll", "shoulder", "elbow"):
        adr += [jq(f"r_{joint_name}"), jq(f"l_{joint_name}"), jv(f"r_{joint_name}"), jv(f"l_{joint_name}")]
    adr += [act("r_hip_x"), act("l_hip_x")]
    for joint_name in ("knee", "ankle", "ankle_roll", "shoulder", "elbow"):
        adr += [act(f"r_{joint_name}"), act(f"l_{joint_name}")]
    adr += [act("waist"), jv("root") + 3]
    for side in ("r", "l"):
        assert act(f"{side}_hip_y") == act(f"{side}_hip_x") + 1 and act(f"{side}_hip_z") == act(f"{side}_hip_x") + 2
    assert len(adr) == N_ADR and min(adr) >= 0
    return np.asarray(adr, dtype=np.int64)


def character():
    """The Character record of the 3D biped (registered as "3d")."""
    from stepstone.characters import biped3d
    from stepstone.characters.base import Character

    model = biped3d.make_spec().compile()
    return Character(
        name="3d",
        make_spec=biped3d.make_spec,
        layout=layout,
        control_step=control_step,
        fields=FIELDS,
        nominal_table=nominal_table,
        n_char_qpos=model.nq,
        n_char_qvel=model.nv,
        torque_limits_nm=biped3d.torque_limits_nm(),
        description="3D biped with ball hips, waist and arms, 70 kg, 3D SIMBICON",
        callback_address=callback_address,
        userdata_rows=userdata_rows,
        start_pose=start_pose,
        magic=MAGIC,
        planar=False,
    )
