"""What a character gives the simulation layer: the Character record (the registry
by name is `characters.registry`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import mujoco
import numpy as np

from stepstone.characters import kernel


@dataclasses.dataclass(frozen=True)
class Character:
    """A walker: its MJCF, its controller's kind and table, and what the controller reads.

    The controller itself (torques, bookkeeping, checks, the mjcb_control callback)
    is the shared kernel's (`characters.kernel`), which runs each simulation with the
    torques of its character's `kind`."""

    name: str
    kind: int  # kernel.PLANAR or kernel.BIPED3D: the torques the kernel applies
    make_spec: Callable[[], mujoco.MjSpec]
    layout: Callable[[mujoco.MjModel], np.ndarray]  # the kernel's addresses in a model
    fields: tuple[str, ...]  # per-state fields of the FSM table
    nominal_table: Callable[..., np.ndarray]
    n_char_qpos: int  # qpos entries that belong to the character (a prefix)
    n_char_qvel: int
    torque_limits_nm: dict[str, float]
    description: str
    # (model, data, adr) -> None: the pose and speed a warm-up walk from rest starts from
    start_pose: Callable[[mujoco.MjModel, mujoco.MjData, np.ndarray], None]
    planar: bool = True  # moves in the x-z plane only (replays as sagittal poses)
    foot_half_length_m: float = 0.11  # half the sole's length, heel to toe

    @property
    def field_index(self) -> dict[str, int]:
        """Column of each FSM table field."""
        return {name: i for i, name in enumerate(self.fields)}

    @property
    def magic(self) -> float:
        """The first userdata slot of this character's simulations."""
        return kernel.MAGIC[self.kind]

    @property
    def controller_stamp(self) -> dict:
        """`kernel.controller_stamp` of this character's kind: its control law's revision and constants."""
        return kernel.controller_stamp(self.kind)

    def userdata_rows(self, model, *arrays) -> np.ndarray:
        return kernel.userdata_rows(self.kind, model, *arrays)

    def control_step(self, *args):
        """kernel.control_step for this character (the warm-up walk, between mj_step1 and 2)."""
        return kernel.control_step(self.kind, *args)

