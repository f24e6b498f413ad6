"""What a character gives the simulation layer, and the registry by name."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import mujoco
import numpy as np

from stepstone.errors import InvalidInput


@dataclasses.dataclass(frozen=True)
class Character:
    """A walker: its MJCF, its controller and what the controller reads."""

    name: str
    make_spec: Callable[[], mujoco.MjSpec]
    layout: Callable[[mujoco.MjModel], np.ndarray]
    control_step: Callable  # numba kernel, see planar_simbicon.control_step
    fields: tuple[str, ...]  # per-state fields of the FSM table
    nominal_table: Callable[..., np.ndarray]
    n_char_qpos: int  # qpos entries that belong to the character (a prefix)
    n_char_qvel: int
    torque_limits_nm: dict[str, float]
    description: str
    # the address of the controller as a C mjcb_control (see planar_simbicon.mjcb_control)
    callback_address: Callable[[], int] | None = None
    # (model, istate, xstate, records, params, modified, nominal, adr, qlast) -> userdata rows
    userdata_rows: Callable[..., np.ndarray] | None = None
    # (model, data, adr) -> None: the pose and speed a warm-up walk from rest starts from
    start_pose: Callable[[mujoco.MjModel, mujoco.MjData, np.ndarray], None] | None = None
    # the first userdata slot of this character's simulations: each callback runs only its own
    magic: float = 2718281.8284590452
    planar: bool = True  # moves in the x-z plane only (replays as sagittal poses)

    @property
    def field_index(self) -> dict[str, int]:
        """Column of each FSM table field."""
        return {name: i for i, name in enumerate(self.fields)}


def _planar() -> Character:
    from stepstone.characters import planar, planar_simbicon

    model = planar.make_spec().compile()
    return Character(
        name="planar",
        make_spec=planar.make_spec,
        layout=planar_simbicon.layout,
        control_step=planar_simbicon.control_step,
        fields=planar_simbicon.FIELDS,
        nominal_table=planar_simbicon.nominal_table,
        n_char_qpos=model.nq,
        n_char_qvel=model.nv,
        torque_limits_nm=planar.torque_limits_nm(),
        description="planar 7-link biped with waist and arms, 70 kg, SIMBICON",
        callback_address=planar_simbicon.callback_address,
        userdata_rows=planar_simbicon.userdata_rows,
        start_pose=planar_simbicon.start_pose,
        magic=planar_simbicon.MAGIC,
    )


def _3d() -> Character:
    from stepstone.characters import simbicon3d

    return simbicon3d.character()


_REGISTRY: dict[str, Callable[[], Character]] = {"planar": _planar, "3d": _3d}


def character_names() -> list[str]:
    return list(_REGISTRY)


@functools.cache
def get_character(name: str = "planar") -> Character:
    key = name.lower()
    if key not in _REGISTRY:
        raise InvalidInput(f"unknown character {name!r}; known: {', '.join(_REGISTRY)}")
    return _REGISTRY[key]()
