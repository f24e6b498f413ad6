"""Planar SIMBICON (Yin, Loken, van de Panne 2007): the planar character's controller table.

The state machine is data: a table of shape (4 states, len(FIELDS)) holds, per
state, the joint targets, the balance gains cd / cv and the dwell time. States
0 and 1 are right stance, 2 and 3 mirror them with the left leg; states 0 and 2
end after `dwell` seconds, states 1 and 3 end `dwell` seconds after the swing
foot touches down. The torso (the pelvis, which the hips carry) and the swing
hip are servoed in the world frame; the stance hip takes
tau_stance = -tau_torso - tau_swing (less the waist's reaction on the pelvis).

The torques, the bookkeeping and the callback are the shared kernel's
(`characters.kernel`, `_torques_planar`); this module holds the nominal table,
the start pose and the Character record.
"""

from __future__ import annotations

import numpy as np

from stepstone.characters import kernel, planar
from stepstone.characters.base import Character

FIELDS = kernel.FIELDS_PLANAR
F = {name: i for i, name in enumerate(FIELDS)}
N_FIELDS = len(FIELDS)
N_STATES = kernel.N_STATES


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


_START_SPEED_M_S = 0.6


def start_pose(model, data, adr) -> None:
    """Where the warm-up walk from rest starts: moving forward, left hip back."""
    data.qvel[adr[kernel.A_ROOT_X]] = _START_SPEED_M_S
    data.qpos[adr[kernel.PA_HIP + kernel.LEFT]] = -0.3


def character() -> Character:
    """The Character record of the planar biped (registered as "planar")."""
    model = planar.make_spec().compile()
    return Character(
        name="planar",
        kind=kernel.PLANAR,
        make_spec=planar.make_spec,
        layout=kernel.planar_layout,
        fields=FIELDS,
        nominal_table=nominal_table,
        n_char_qpos=model.nq,
        n_char_qvel=model.nv,
        torque_limits_nm=planar.torque_limits_nm(),
        description="planar 7-link biped with waist and arms, 70 kg, SIMBICON",
        start_pose=start_pose,
        foot_half_length_m=0.11,
    )
