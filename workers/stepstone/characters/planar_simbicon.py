"""Planar SIMBICON (Yin, Loken, van de Panne 2007), vectorised across simulations.

The state machine is data: a table of shape (4 states, len(FIELDS)) holds, per
state, the joint targets, the balance gains cd / cv and the dwell time. States
0 and 1 are right stance, 2 and 3 mirror them with the left leg; states 0 and 2
end after `dwell` seconds, states 1 and 3 end `dwell` seconds after the swing
foot touches down. The torso (the pelvis, which the hips carry) and the swing
hip are servoed in the world frame; the stance hip takes
tau_stance = -tau_torso - tau_swing (less the waist's reaction on the pelvis).

`control_step` is one millisecond of controller and episode bookkeeping for
every live simulation of a batch, compiled with numba so that Python's cost is
paid once per batch step, not once per simulation. The same function runs the
serial evaluator (a batch of one), which keeps the two bit-identical.
"""

from __future__ import annotations

import numba
import numpy as np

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
I_FSM, I_STEPS, I_INVOKED, I_ACTIVE, I_STATUS, I_EDGE_DONE = range(6)
N_ISTATE = 6
(X_TSTATE, X_TCONTACT, X_TIME, X_STANCE_X0, X_STANCE_START_X, X_PREV_SWING_X,
 X_FAIL_T, X_LAST_TOUCH) = range(8)
N_XSTATE = 8

# Per-simulation scene inputs (floats), set by the task.
(P_EDGE_X, P_GROUND_X0, P_STEP_H, P_TAN_SLOPE, P_N_WARM, P_N_TASK, P_N_ACTIVE,
 P_INVOKE_ON_HAND, P_T_MAX, P_LOSE_CONTACT_S) = range(10)
N_PARAMS = 10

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


@numba.njit(cache=True, nogil=True)
def _pd(kp, kd, target, q, qd):
    return kp * (target - q) - kd * qd


@numba.njit(cache=True, nogil=True)
def control_step(ids, qpos, qvel, sens, ctrl, time, adr, nominal, modified,
                 params, istate, xstate, records):
    """Advance controller and bookkeeping by one step for simulations `ids`.

    Writes torques into ctrl; returns how many simulations stopped this step.
    `adr` holds model addresses (see `layout`).
    """
    q_pitch, q_z, q_waist = adr[0], adr[2], adr[3]  # q_z: a sensor address
    stopped = 0
    for i in ids:
        ist = istate[i]
        xs = xstate[i]
        par = params[i]
        rec = records[i]
        s = ist[I_FSM]
        stance = 0 if s < 2 else 1
        swing = 1 - stance
        row = modified[i, s] if ist[I_ACTIVE] == 1 else nominal[s]

        # --- failure checks on the state as it is now
        status = RUNNING
        bad = False
        for j in range(qvel.shape[1]):
            if not np.isfinite(qvel[i, j]) or abs(qvel[i, j]) > 200.0:
                bad = True
        if bad or time[i] + 1e-9 < xs[X_TIME]:
            status = DIVERGED
        phi = qpos[i, q_pitch]
        foot_z_r = sens[i, adr[16]]
        foot_z_l = sens[i, adr[17]]
        if status == RUNNING:
            if sens[i, q_z] - min(foot_z_r, foot_z_l) < _FELL_PELVIS_ABOVE_FOOT_M or abs(phi) > _FELL_PITCH_RAD:
                status = FELL
            elif xs[X_TSTATE] > _STALL_STATE_S or time[i] > par[P_T_MAX]:
                status = STALLED
            elif (par[P_LOSE_CONTACT_S] > 0 and ist[I_INVOKED] >= 0
                  and time[i] - xs[X_LAST_TOUCH] > par[P_LOSE_CONTACT_S]):
                status = LEFT_COURSE  # lost the prop it was pushing
        if status != RUNNING:
            ist[I_STATUS] = status
            xs[X_FAIL_T] = time[i]
            for j in range(ctrl.shape[1]):
                ctrl[i, j] = 0.0
            stopped += 1
            continue
        xs[X_TIME] = time[i] + _DT_S

        # --- sensors
        com_x = sens[i, adr[4]]
        com_vx = sens[i, adr[5]]
        touch_sw = sens[i, adr[6 + swing]]
        touch_shank = sens[i, adr[8]] + sens[i, adr[9]]
        touch_hand = sens[i, adr[10]] + sens[i, adr[11]]
        foot_x_st = sens[i, adr[12 + stance]]
        foot_x_sw = sens[i, adr[12 + swing]]
        ankle_x_st = sens[i, adr[14 + stance]]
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
        ctrl[i, c_knee[swing]] = _pd(_KP, _KD, row[1], qpos[i, knee[swing]], qvel[i, knee[swing]])
        ctrl[i, c_ankle[swing]] = _pd(_KP, _KD, row[2], qpos[i, ankle[swing]], qvel[i, ankle[swing]])
        ctrl[i, c_knee[stance]] = _pd(_KP, _KD, row[3], qpos[i, knee[stance]], qvel[i, knee[stance]])
        ctrl[i, c_ankle[stance]] = _pd(_KP, _KD, row[4], qpos[i, ankle[stance]], qvel[i, ankle[stance]])
        tau_waist = _pd(_KP, _KD, row[6], qpos[i, q_waist], qvel[i, q_waist])
        ctrl[i, c_waist] = tau_waist
        for side in range(2):
            ctrl[i, c_shoulder[side]] = _pd(_KP_ARM, _KD_ARM, row[10], qpos[i, shoulder[side]], qvel[i, shoulder[side]])
            ctrl[i, c_elbow[side]] = _pd(_KP_ARM, _KD_ARM, row[11], qpos[i, elbow[side]], qvel[i, elbow[side]])
        # world-frame swing hip with balance feedback, stance hip by the torso rule
        dphi = qvel[i, q_pitch]
        d = com_x - ankle_x_st
        target = row[0] + row[7] * d + row[8] * com_vx
        tau_swing = _pd(_KP, _KD, target, phi + qpos[i, hip[swing]], dphi + qvel[i, hip[swing]])
        tau_torso = _pd(_KP_TORSO, _KD_TORSO, row[5], phi, dphi)
        ctrl[i, c_hip[swing]] = tau_swing
        ctrl[i, c_hip[stance]] = -tau_torso - tau_swing - tau_waist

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
            xs[X_LAST_TOUCH] = time[i]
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
                    rec[k, R_LEN] = np.sqrt(dx * dx + dz * dz) if par[P_TAN_SLOPE] != 0.0 else dx
                    if dx < 0.0:
                        rec[k, R_LEN] = -abs(rec[k, R_LEN])
                    rec[k, R_LAND_X] = foot_x_sw
                    rec[k, R_LAND_Z] = foot_z_sw
                    rec[k, R_SLIP] = abs(foot_x_st - xs[X_STANCE_START_X])
                    rec[k, R_TIME] = time[i]
                xs[X_STANCE_START_X] = foot_x_sw
                ist[I_STEPS] = k + 1
                ist[I_EDGE_DONE] = 0
                if dx < _BACKWARD_STEP_M:
                    ist[I_STATUS] = STALLED
                    xs[X_FAIL_T] = time[i]
                    stopped += 1
                    continue
                if ist[I_INVOKED] < 0 and par[P_INVOKE_ON_HAND] == 0 and k + 1 >= par[P_N_WARM]:
                    ist[I_INVOKED] = k + 1
                    ist[I_ACTIVE] = 1
                if ist[I_INVOKED] >= 0:
                    scored = k + 1 - ist[I_INVOKED]
                    if scored >= par[P_N_ACTIVE]:
                        ist[I_ACTIVE] = 0
                    if scored >= par[P_N_TASK]:
                        ist[I_STATUS] = DONE
                        stopped += 1
                        continue
            if xs[X_TCONTACT] >= 0.0 and xs[X_TSTATE] - xs[X_TCONTACT] >= row[9]:
                ist[I_FSM] = (s + 1) % 4
                xs[X_TSTATE] = 0.0
                xs[X_TCONTACT] = -1.0
    return stopped


def layout(model) -> np.ndarray:
    """Model addresses `control_step` reads, as one int array."""
    import mujoco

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
    return np.asarray(adr, dtype=np.int64)
