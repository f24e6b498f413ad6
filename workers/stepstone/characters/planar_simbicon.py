"""Planar SIMBICON (Yin, Loken, van de Panne 2007), vectorised across simulations.

The state machine is data: a table of shape (4 states, len(FIELDS)) holds, per
state, the joint targets, the balance gains cd / cv and the dwell time. States
0 and 1 are right stance, 2 and 3 mirror them with the left leg; states 0 and 2
end after `dwell` seconds, states 1 and 3 end `dwell` seconds after the swing
foot touches down. The torso (the pelvis, which the hips carry) and the swing
hip are servoed in the world frame; the stance hip takes
tau_stance = -tau_torso - tau_swing (less the waist's reaction on the pelvis).

`_step_one` is one millisecond of controller and episode bookkeeping for one
simulation, compiled with numba. The evaluators run it inside MuJoCo's step:
`mjcb_control` is a C callback (a numba cfunc) that finds each simulation's
controller state through its userdata, so a batch is stepped many milliseconds
per call with no Python in between, on the batch's threads. The serial
evaluator runs the same callback in plain mj_step, which keeps the two
bit-identical. `control_step` runs `_step_one` across simulations from Python,
between mj_step1 and mj_step2 (the warm-up walk of `gait.start_state`).
"""

from __future__ import annotations

import mujoco
import numba
import numpy as np
from numba import types

from stepstone.characters import mjcb
from stepstone.characters.mjcb import address_of, f64_ptr, i32_ptr, i64_ptr

# Per-state fields of the FSM table. Angles in rad, gains in rad/m and rad/(m/s),
# dwell in s. Hip targets are world-frame (thigh against vertical); the rest are
# joint angles.
FIELDS = (
    "swing_hip",
    "swing_knee",
    "swing_ankle",
    "stance_knee",
    "stance_ankle",
    "torso",
    "waist",
    "cd",
    "cv",
    "dwell",
    "shoulder",
    "elbow",
)
F = {name: i for i, name in enumerate(FIELDS)}
N_FIELDS = len(FIELDS)
N_STATES = 4


def nominal_table(*, shoulder: float = 0.0, elbow: float = -0.2) -> np.ndarray:
    """JSimbicon's 2D walk (SPEC §1, Table 1), both stances alike."""
    s0 = dict(swing_hip=0.4, swing_knee=-1.1, swing_ankle=0.2, stance_knee=-0.05,
              stance_ankle=0.2, torso=0.0, waist=0.0, cd=0.0, cv=0.2, dwell=0.3,
              shoulder=shoulder, elbow=elbow)
    s1 = dict(swing_hip=-0.7, swing_knee=-0.05, swing_ankle=0.2, stance_knee=-0.1,
              stance_ankle=0.2, torso=0.0, waist=0.0, cd=2.2, cv=0.0, dwell=0.01,
              shoulder=shoulder, elbow=elbow)
    table = np.zeros((N_STATES, len(FIELDS)))
    for state, row in enumerate((s0, s1, s0, s1)):
        for name, value in row.items():
            table[state, F[name]] = value
    return table


# PD gains (N·m/rad, N·m·s/rad).
_KP, _KD = 300.0, 30.0
_KP_TORSO, _KD_TORSO = 1000.0, 100.0
_KP_ARM, _KD_ARM = 100.0, 10.0

# Episode status codes; 0 is running.
RUNNING, DONE, FELL, STALLED, LEFT_COURSE, DIVERGED = range(6)
STATUS_REASON = {DONE: None, FELL: "fell", STALLED: "stalled",
                 LEFT_COURSE: "left the course", DIVERGED: "simulation diverged"}

# Indices into the per-simulation integer and float state rows.
# I_LIVE_STEPS counts the physics steps taken while running (the callback's).
I_FSM, I_STEPS, I_INVOKED, I_ACTIVE, I_STATUS, I_EDGE_DONE, I_LIVE_STEPS = range(7)
N_ISTATE = 7
(X_TSTATE, X_TCONTACT, X_TIME, X_STANCE_START_X, X_PREV_SWING_X,
 X_FAIL_T, X_LAST_TOUCH, X_LAST_T) = range(8)
N_XSTATE = 8  # X_LAST_T: the time of the callback's last update (-1 before the first)

# Per-simulation scene inputs (floats), set by the task.
# P_ALONG_SLOPE: 1 when step lengths count along the ground (an incline), 0 horizontally.
(P_EDGE_X, P_ALONG_SLOPE, P_N_WARM, P_N_TASK, P_N_ACTIVE,
 P_INVOKE_ON_HAND, P_T_MAX, P_LOSE_CONTACT_S) = range(8)
N_PARAMS = 8

# Records per step, indexed by the step's footfall number since the start.
MAX_STEPS = 64
R_LEN, R_LAND_X, R_LAND_Z, R_H_EDGE, R_CONTACT, R_SLIP, R_TIME = range(7)
N_RECORD = 7

_FELL_PELVIS_ABOVE_FOOT_M = 0.45
_FELL_PITCH_RAD = 1.2
_STALL_STATE_S = 2.0
_BACKWARD_STEP_M = -0.1
_LIFTOFF_GRACE_S = 0.08
_TOUCH_N = 1.0
_DT_S = 0.001
N_ADR = 39  # entries of `layout`


@numba.njit(cache=True, nogil=True)
def _pd(kp, kd, target, q, qd):
    return kp * (target - q) - kd * qd


@numba.njit(cache=True, nogil=True)
def _step_one(qpos, qvel, sens, ctrl, time, adr, nominal, modified, par, ist, xs, rec):
    """One simulation's millisecond: its rows of the arrays of `control_step`.

    Returns 1 if the simulation stopped this step, else 0.
    """
    q_pitch, q_z, q_waist = adr[0], adr[2], adr[3]  # q_z: a sensor address
    s = ist[I_FSM]
    stance = 0 if s < 2 else 1
    swing = 1 - stance
    row = modified[s] if ist[I_ACTIVE] == 1 else nominal[s]

    # --- failure checks on the state as it is now
    status = RUNNING
    bad = False
    for j in range(qvel.shape[0]):
        if not np.isfinite(qvel[j]) or abs(qvel[j]) > 200.0:
            bad = True
    if bad or time + 1e-9 < xs[X_TIME]:
        status = DIVERGED
    phi = qpos[q_pitch]
    foot_z_r = sens[adr[16]]
    foot_z_l = sens[adr[17]]
    if status == RUNNING:
        if sens[q_z] - min(foot_z_r, foot_z_l) < _FELL_PELVIS_ABOVE_FOOT_M or abs(phi) > _FELL_PITCH_RAD:
            status = FELL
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
    com_x = sens[adr[4]]
    com_vx = sens[adr[5]]
    touch_sw = sens[adr[6 + swing]]
    touch_shank = sens[adr[8]] + sens[adr[9]]
    touch_hand = sens[adr[10]] + sens[adr[11]]
    foot_x_st = sens[adr[12 + stance]]
    foot_x_sw = sens[adr[12 + swing]]
    ankle_x_st = sens[adr[14 + stance]]
    foot_z_sw = foot_z_l if swing == 1 else foot_z_r
    foot_z_st = foot_z_r if swing == 1 else foot_z_l
    k = ist[I_STEPS]

    # --- torques: local PD on knees, ankles, waist, arms
    hip = adr[18:20]
    knee = adr[20:22]
    ankle = adr[22:24]
    shoulder = adr[24:26]
    elbow = adr[26:28]
    c_hip = adr[28:30]
    c_knee = adr[30:32]
    c_ankle = adr[32:34]
    c_shoulder = adr[34:36]
    c_elbow = adr[36:38]
    c_waist = adr[38]
    ctrl[c_knee[swing]] = _pd(_KP, _KD, row[1], qpos[knee[swing]], qvel[knee[swing]])
    ctrl[c_ankle[swing]] = _pd(_KP, _KD, row[2], qpos[ankle[swing]], qvel[ankle[swing]])
    ctrl[c_knee[stance]] = _pd(_KP, _KD, row[3], qpos[knee[stance]], qvel[knee[stance]])
    ctrl[c_ankle[stance]] = _pd(_KP, _KD, row[4], qpos[ankle[stance]], qvel[ankle[stance]])
    tau_waist = _pd(_KP, _KD, row[6], qpos[q_waist], qvel[q_waist])
    ctrl[c_waist] = tau_waist
    for side in range(2):
        ctrl[c_shoulder[side]] = _pd(_KP_ARM, _KD_ARM, row[10], qpos[shoulder[side]], qvel[shoulder[side]])
        ctrl[c_elbow[side]] = _pd(_KP_ARM, _KD_ARM, row[11], qpos[elbow[side]], qvel[elbow[side]])
    # world-frame swing hip with balance feedback, stance hip by the torso rule
    dphi = qvel[q_pitch]
    d = com_x - ankle_x_st
    target = row[0] + row[7] * d + row[8] * com_vx
    tau_swing = _pd(_KP, _KD, target, phi + qpos[hip[swing]], dphi + qvel[hip[swing]])
    tau_torso = _pd(_KP_TORSO, _KD_TORSO, row[5], phi, dphi)
    ctrl[c_hip[swing]] = tau_swing
    ctrl[c_hip[stance]] = -tau_torso - tau_swing - tau_waist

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
        if xs[X_TSTATE] >= row[9]:
            ist[I_FSM] = s + 1
            xs[X_TSTATE] = 0.0
            xs[X_TCONTACT] = -1.0
    else:
        if xs[X_TCONTACT] < 0.0 and touch_sw > _TOUCH_N:
            xs[X_TCONTACT] = xs[X_TSTATE]
            # a footfall: record the step that ends here
            if k < MAX_STEPS:
                dx = foot_x_sw - foot_x_st
                dz = foot_z_sw - foot_z_st
                rec[k, R_LEN] = np.sqrt(dx * dx + dz * dz) if par[P_ALONG_SLOPE] != 0.0 else dx
                if dx < 0.0:
                    rec[k, R_LEN] = -abs(rec[k, R_LEN])
                rec[k, R_LAND_X] = foot_x_sw
                rec[k, R_LAND_Z] = foot_z_sw
                rec[k, R_SLIP] = abs(foot_x_st - xs[X_STANCE_START_X])
                rec[k, R_TIME] = time
            xs[X_STANCE_START_X] = foot_x_sw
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
        if xs[X_TCONTACT] >= 0.0 and xs[X_TSTATE] - xs[X_TCONTACT] >= row[9]:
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
    step inside MuJoCo's instead, through `mjcb_control`.
    """
    stopped = 0
    for i in ids:
        stopped += _step_one(qpos[i], qvel[i], sens[i], ctrl[i], time[i], adr, nominal, modified[i],
                             params[i], istate[i], xstate[i], records[i])
    return stopped


# --- the controller as MuJoCo's control callback
#
# mjcb_control runs `_step_one` inside mj_step, before actuation, where qpos,
# qvel, time and the position and velocity sensors are those of the state being
# stepped and the acceleration sensors (touch) those of the previous step: what
# `control_step` sees between mj_step1 and mj_step2. A simulation is ours if its
# model has N_USERDATA userdata and its userdata starts with MAGIC; the rest of
# the userdata row holds the addresses of its rows of the controller's arrays
# (which live outside MjData, so that MuJoCo's automatic reset on instability,
# which zeroes userdata, loses only the link, never the records) and the sizes.
# A stopped simulation is left as it stopped (zero torques after a failure).
# mj_forward also runs the callback: a second call at the time of the last
# update does nothing, so a step's bookkeeping happens once.

MAGIC = 2718281.8284590452
_N_WARNING = 7  # mjNWARNING
_WARN_BADQPOS, _WARN_BADQVEL, _WARN_BADQACC = 3, 4, 5  # mjtWarning
(U_MAGIC, U_ISTATE, U_XSTATE, U_RECORDS, U_PARAMS, U_MODIFIED, U_NOMINAL, U_ADR, U_QLAST,
 U_NQ, U_NV, U_NU, U_NSENS) = range(13)
N_USERDATA = 16  # the models' nuserdata (planar.make_spec sets it)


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
    stopped = _step_one(qpos, qvel, sens, ctrl, time, adr, nominal, modified, par, ist, xs, rec)
    xs[X_LAST_T] = time
    for j in range(nq):
        qlast[j] = qpos[j]
    if not stopped:
        ist[I_LIVE_STEPS] += 1
    elif ist[I_STATUS] == DIVERGED:
        # it goes on, uncontrolled, to the end of the batch's call, where MuJoCo may
        # reset it (bad qpos, qvel or qacc): count those warnings as raised, so that
        # MuJoCo does not print them for a simulation already failed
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
        raise RuntimeError("planar_simbicon's numba cache predates mjcb.py's struct offsets: delete "
                           "stepstone/characters/__pycache__ and run again")
    return mjcb_control.address


def userdata_rows(model, istate, xstate, records, params, modified, nominal, adr, qlast) -> np.ndarray:
    """The userdata rows (n, N_USERDATA) that hand simulation i's rows of these arrays to `mjcb_control`.

    The arrays must stay alive, C-contiguous and unmoved while the simulations step.
    """
    return checked_userdata_rows(model, istate, xstate, records, params, modified, nominal, adr, qlast,
                                 n_fields=N_FIELDS, n_adr=N_ADR, n_userdata=N_USERDATA)


def checked_userdata_rows(model, istate, xstate, records, params, modified, nominal, adr, qlast, *,
                          n_fields: int, n_adr: int, n_userdata: int) -> np.ndarray:
    """`userdata_rows` for any controller that shares this module's state rows and
    userdata scheme (the 3D one does), with its own table width and layout size."""
    n = len(istate)
    checks = ((istate, np.int64, (n, N_ISTATE)), (xstate, np.float64, (n, N_XSTATE)),
              (records, np.float64, (n, MAX_STEPS, N_RECORD)), (params, np.float64, (n, N_PARAMS)),
              (modified, np.float64, (n, N_STATES, n_fields)), (nominal, np.float64, (N_STATES, n_fields)),
              (adr, np.int64, (n_adr,)), (qlast, np.float64, (n, model.nq)))
    for a, dtype, shape in checks:
        if a.dtype != dtype or a.shape != shape or not a.flags.c_contiguous:
            raise ValueError(f"controller array {a.dtype}{a.shape} is not C-contiguous {np.dtype(dtype)}{shape}")
    if model.nuserdata != n_userdata:
        raise ValueError(f"the model has nuserdata {model.nuserdata}, the controller needs {n_userdata}")
    if model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_ACTUATION:
        raise ValueError("the model disables actuation, and with it mjcb_control: the controller would never run")
    rows = np.zeros((n, n_userdata))
    i = np.arange(n)

    def each(a):  # the address of each simulation's row
        return a.ctypes.data + i * a.strides[0]

    rows[:, U_MAGIC] = MAGIC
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
    assert rows.max() < 2.0**53  # addresses are exact as float64
    return rows


def start_pose(model, data, adr) -> None:
    """Where the warm-up walk from rest starts: moving forward, left hip back."""
    data.qvel[adr[1]] = _START_SPEED_M_S
    data.qpos[adr[18 + 1]] = -0.3


_START_SPEED_M_S = 0.6


def layout(model) -> np.ndarray:
    """Model addresses `control_step` reads, as one int array.

    Entries 1 (the root's x, in qpos and qvel alike) and 12, 13 (the sensor
    addresses of the right and left foot's x) mean the same for every
    character: the simulation layer reads them."""

    def jq(name):
        return model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)]

    def sa(name, k=0):
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
        return model.sensor_adr[sid] + k

    def act(name):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)

    adr = [jq("root_pitch"), jq("root_x"), sa("pelvis_pos", 2), jq("waist"),
           sa("com"), sa("com_vel"),
           sa("r_foot_touch"), sa("l_foot_touch"), sa("r_shank_touch"), sa("l_shank_touch"),
           sa("r_hand_touch"), sa("l_hand_touch"),
           sa("r_foot_pos"), sa("l_foot_pos"), sa("r_ankle_pos"), sa("l_ankle_pos"),
           sa("r_foot_pos", 2), sa("l_foot_pos", 2)]
    for joint in ("hip", "knee", "ankle", "shoulder", "elbow"):
        adr += [jq(f"r_{joint}"), jq(f"l_{joint}")]
    for joint in ("hip", "knee", "ankle", "shoulder", "elbow"):
        adr += [act(f"r_{joint}"), act(f"l_{joint}")]
    adr.append(act("waist"))
    # qpos and qvel addresses coincide for the planar character (hinges and slides)
    assert (model.jnt_qposadr == model.jnt_dofadr).all()
    assert len(adr) == N_ADR
    return np.asarray(adr, dtype=np.int64)
