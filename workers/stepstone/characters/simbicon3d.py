"""3D SIMBICON (Yin, Loken, van de Panne 2007) for the 3D biped (`biped3d`), SPEC §1 and §1b.

The state machine, the episode bookkeeping, the failure checks and the
callback are the shared kernel's (`characters.kernel`, whose `_torques_3d` are
the torques described here); this module holds the nominal table, the start
pose and the Character record.

Torques. The torso (the pelvis, which the hips carry) is servoed in the world
frame to the heading +x, leaning `torso` in the sagittal plane and `torso_lat`
in the coronal one, stiffly in roll, pitch and yaw. The swing thigh is servoed
to a world orientation in the heading frame (the pelvis's yaw): pitched
`swing_hip` + cd·d + cv·v forward and abducted `swing_hip_lat` + cd_lat·d_lat +
cv_lat·v_lat away from the stance leg, d and v the centre of mass relative to
the stance foot (its own centre of mass, mid-sole) and its velocity, in the heading frame (quaternion PD on the
shortest arc). The stance hip takes tau_stance = -tau_torso - tau_swing (less
the waist's reaction on the pelvis) as 3-vectors; each ball hip's three motors
get the torque in the thigh's frame, the stance hip's twist (about the thigh's
own axis) kept within `stance_twist_m` (0.05 m) times the stance sole's touch
force: what a sole can hold against the ground. Unbounded, the torso's yaw servo
spins the stance foot until the hip's stop catches the thigh
(docs/measurements.md#stance-twist). Knees, ankles (pitch and roll), the waist
and the arms are PD-servoed locally.

States 1 and 3 take the swing leg over from states 0 and 2 gradually: its
targets (hip pitch, knee, ankle) move linearly from the previous state's to
their own over `kernel.BLEND_3D_S`. Switched at once, the jump loads the
stance hip, whose torque is the swing hip's reaction, and the stance foot
slides (see docs/measurements.md#swing-blend).

Signs are the planar character's: hip flexion +, knee flexion -, ankle toe-up
+, a positive torso angle tilts the torso backwards (so a forward lean is
negative). Lateral fields are mirrored by side: `swing_hip_lat` > 0 abducts the
swing leg, `torso_lat` > 0 leans the torso towards the stance side,
`stance_ankle_lat` > 0 inverts the stance foot (raises its outer edge).
"""

from __future__ import annotations

import numpy as np

from stepstone.characters import biped3d, kernel
from stepstone.characters.base import Character

# Per-state fields of the FSM table: planar's, in planar's meaning, then the lateral ones.
FIELDS = kernel.FIELDS_3D
F = {name: i for i, name in enumerate(FIELDS)}
N_FIELDS = len(FIELDS)
N_STATES = kernel.N_STATES


def nominal_table(*, shoulder: float = 0.0, elbow: float = -0.2) -> np.ndarray:
    """The 3D Table-1 walk (SPEC §1b) with a forward torso lean, both stances alike
    (state 1's swing ankle lowered to land the foot flat, see _S1_SWING_ANKLE_RAD)."""
    common = dict(torso=_TORSO_LEAN_RAD, waist=0.0, cd=0.546, cv=0.183, shoulder=shoulder, elbow=elbow,
                  swing_hip_lat=0.0, cd_lat=0.5, cv_lat=0.3, torso_lat=0.0, stance_ankle_lat=0.0)
    s0 = dict(common, swing_hip=0.54, swing_knee=-1.143, swing_ankle=0.6, stance_knee=-0.05,
              stance_ankle=0.0, dwell=0.281)
    s1 = dict(common, swing_hip=-0.037, swing_knee=-0.05, swing_ankle=_S1_SWING_ANKLE_RAD, stance_knee=-0.1,
              stance_ankle=0.0, dwell=0.01)
    table = np.zeros((N_STATES, N_FIELDS))
    for state, row in enumerate((s0, s1, s0, s1)):
        for name, value in row.items():
            table[state, F[name]] = value
    return table


# Forward torso lean: it sets the speed (upright, it walks in place). With the longer swing
# (hip, knee, dwell and balance gains above) it walks 0.37 m steps at 0.82 m/s; a larger lean
# walks too fast to keep its footing on ice (docs/measurements.md#a-longer-stride-gait).
_TORSO_LEAN_RAD = -0.166
# The swing ankle as the foot comes down (state 1): lowered so that the foot lands nearly flat;
# landing heel first, it rolls onto the sole, which the slip record counts
# (see docs/measurements.md#landing-ankle).
_S1_SWING_ANKLE_RAD = -0.1


_START_SPEED_M_S = 0.6
_START_SWING_HIP_RAD = -0.3  # left hip back


def start_pose(model, data, adr) -> None:
    """Where the warm-up walk from rest starts: moving forward, left hip back."""
    data.qvel[adr[kernel.A_ROOT_X]] = _START_SPEED_M_S
    data.qpos[adr[kernel.A_ROOT_X] + kernel.VEC_Z] -= 0.0055  # the right sole on the ground: a foot in the air spins
    h = adr[kernel.A_HIP_Q + kernel.LEFT]
    half = 0.5 * _START_SWING_HIP_RAD  # about -y
    data.qpos[h:h + 4] = (np.cos(half), 0.0, -np.sin(half), 0.0)


def character() -> Character:
    """The Character record of the 3D biped (registered as "3d")."""
    model = biped3d.make_spec().compile()
    return Character(
        name="3d",
        make_spec=biped3d.make_spec,
        kind=kernel.BIPED3D,
        layout=kernel.layout_3d,
        fields=FIELDS,
        nominal_table=nominal_table,
        n_char_qpos=model.nq,
        n_char_qvel=model.nv,
        torque_limits_nm=biped3d.torque_limits_nm(),
        description="3D biped with ball hips, waist and arms, 70 kg, 3D SIMBICON",
        start_pose=start_pose,
        planar=False,
        foot_half_length_m=0.11,
    )
