"""A controller inside MuJoCo's step: struct access from numba and mjcb_control.

A numba `cfunc` installed as `mjcb_control` runs in every mj_step (also on the
worker threads of a `mujoco.batch.Batch`, which call C callbacks without the
GIL), so a batch can be stepped many milliseconds per call. The callback gets
raw `mjModel*` and `mjData*`; it reads their fields at the byte offsets below.

The offsets are those of MuJoCo 4.0.1 (include/mujoco/mjdata.h, mjmodel.h; the
project pins that version). `check_offsets` compares them with a live model and
data once per process, before the callback is first installed, and raises if
they do not match: a MuJoCo upgrade that moves these fields must update them
(run `python -m stepstone.characters.mjcb` to print the offsets found by
scanning the structs).
"""

from __future__ import annotations

import contextlib
import ctypes
import threading

import mujoco
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

# byte offsets in mjData
D_WARNING = 160264  # mjWarningStat warning[mjNWARNING], {int lastinfo, int number} each
WARNING_STAT_BYTES = 8  # sizeof(mjWarningStat)
WARNING_NUMBER = 4  # byte offset of `number` in an mjWarningStat (after `lastinfo`)
D_TIME = 160648  # mjtNum time
D_QPOS = 160688  # mjtNum* qpos
D_QVEL = 160696  # mjtNum* qvel
D_CTRL = 160744  # mjtNum* ctrl
D_QFRC_APPLIED = 160752  # mjtNum* qfrc_applied (the push of stepstone.perturb)
D_USERDATA = 160808  # mjtNum* userdata
D_SENSORDATA = 160816  # mjtNum* sensordata
# byte offsets in mjModel
M_NUSERDATA = 736  # mjtSize nuserdata

_DATA_POINTERS = {"qpos": D_QPOS, "qvel": D_QVEL, "ctrl": D_CTRL, "qfrc_applied": D_QFRC_APPLIED,
                  "userdata": D_USERDATA, "sensordata": D_SENSORDATA}


# --- typed memory access inside numba (addresses are int64)

@intrinsic
def address_of(typingctx, ptr):
    """The int64 address of a void pointer."""
    if ptr != types.voidptr:
        return None

    def codegen(context, builder, signature, args):
        return builder.ptrtoint(args[0], ir.IntType(64))

    return types.int64(types.voidptr), codegen


def _typed_pointer(element, doc):
    """An intrinsic: the `element` pointer at an int64 address, for numba.carray."""
    ptr_type = types.CPointer(element)

    def pointer(typingctx, addr):
        if not isinstance(addr, types.Integer):
            return None

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(ptr_type))

        return ptr_type(types.int64), codegen

    pointer.__doc__ = doc
    return intrinsic(pointer)


f64_ptr = _typed_pointer(types.float64, "A float64 pointer at an int64 address, for numba.carray.")
i32_ptr = _typed_pointer(types.int32, "An int32 pointer at an int64 address, for numba.carray.")
i64_ptr = _typed_pointer(types.int64, "An int64 pointer at an int64 address, for numba.carray.")


# --- the layout check

def current_offsets() -> tuple:
    """What a callback's `_compiled_offsets()` must return: the struct offsets above and
    MuJoCo's warning indices, for the check that its numba cache is not stale."""
    return (D_WARNING, D_TIME, D_QPOS, D_QVEL, D_CTRL, D_QFRC_APPLIED, D_USERDATA, D_SENSORDATA, M_NUSERDATA,
            int(mujoco.mjtWarning.mjNWARNING), int(mujoco.mjtWarning.mjWARN_BADQPOS),
            int(mujoco.mjtWarning.mjWARN_BADQVEL), int(mujoco.mjtWarning.mjWARN_BADQACC))


def _read(address: int, ctype):
    return ctype.from_address(address).value


def offsets_match(model: mujoco.MjModel, data: mujoco.MjData) -> list[str]:
    """The fields whose offsets do not match this model and data ([] if all do)."""
    bad = []
    for name, off in _DATA_POINTERS.items():
        if _read(data._address + off, ctypes.c_uint64) != getattr(data, name).ctypes.data:
            bad.append(f"mjData.{name}")
    if _read(data._address + D_TIME, ctypes.c_double) != data.time:
        bad.append("mjData.time")
    for i, w in enumerate(data.warning):
        at = data._address + D_WARNING + WARNING_STAT_BYTES * i
        if (_read(at, ctypes.c_int32), _read(at + WARNING_NUMBER, ctypes.c_int32)) != (w.lastinfo, w.number):
            bad.append(f"mjData.warning[{i}]")
    if _read(model._address + M_NUSERDATA, ctypes.c_int64) != model.nuserdata:
        bad.append("mjModel.nuserdata")
    return bad


def _probe() -> tuple[mujoco.MjModel, mujoco.MjData]:
    """A model whose state arrays are non-empty (no two fields alias), with unusual sizes."""
    spec = mujoco.MjSpec.from_string("""
    <mujoco>
      <worldbody>
        <body name="b"><joint name="a" type="slide"/><geom size=".1"/><site name="s"/></body>
        <body name="m" mocap="true"/>
      </worldbody>
      <equality><weld body1="b" body2="m" active="false"/></equality>
      <actuator><general joint="a" dyntype="filter"/></actuator>
      <sensor><framepos objtype="site" objname="s"/></sensor>
    </mujoco>""")
    spec.nuserdata = 3_141_593
    model = spec.compile()
    data = mujoco.MjData(model)
    data.time = 2718.28125
    for i, w in enumerate(data.warning):
        w.lastinfo, w.number = 1_000_003 + i, 2_000_003 + i
    return model, data


_checked = False


def check_offsets() -> None:
    """Raise unless the struct offsets hold for this MuJoCo (once per process)."""
    global _checked
    if _checked:
        return
    model, data = _probe()
    bad = offsets_match(model, data)
    if bad:
        raise RuntimeError(
            f"MuJoCo {mujoco.__version__}'s struct layout differs from 4.0.1's at {', '.join(bad)}: "
            "update the offsets in stepstone/characters/mjcb.py (python -m stepstone.characters.mjcb "
            "prints the ones it finds)")
    _checked = True


def scan_offsets() -> dict[str, list[int]]:
    """Candidate offsets found by scanning the probe's structs for known values (a maintenance aid)."""
    model, data = _probe()

    def scan(address, value, dtype, nbytes):
        words = np.frombuffer(ctypes.string_at(address, nbytes), dtype=dtype)
        return [int(i) * words.itemsize for i in np.flatnonzero(words == value)]

    # mjData is large (its solver statistics come first); stay within it
    nbytes = (D_SENSORDATA + 8) // 8 * 8
    out = {f"mjData.{name}": scan(data._address, getattr(data, name).ctypes.data, np.uint64, nbytes)
           for name in _DATA_POINTERS}
    out["mjData.time"] = scan(data._address, data.time, np.float64, nbytes)
    out["mjData.warning"] = scan(data._address, data.warning[0].lastinfo, np.int32, nbytes)
    out["mjModel.nuserdata"] = scan(model._address, model.nuserdata, np.int64, 4096)
    return out


# --- installing a callback for the duration of a run

_CFUNC_TYPE = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)
_lock = threading.Lock()
_depth = 0
_previous = None
_installed = None  # the ctypes function object, alive while installed


@contextlib.contextmanager
def control_callback(address: int):
    """Install the C function at `address` as mjcb_control; restore the previous one after.

    Re-entrant (a run inside a run keeps the callback); runs from several Python
    threads share one installation. The callback must ignore data that is not
    its own, since mjcb_control is global.
    """
    global _depth, _previous, _installed
    check_offsets()
    with _lock:
        if _depth == 0:
            _previous = mujoco.get_mjcb_control()
            _installed = _CFUNC_TYPE(address)
            mujoco.set_mjcb_control(_installed)
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                mujoco.set_mjcb_control(_previous)
                _previous = _installed = None


if __name__ == "__main__":
    print(f"MuJoCo {mujoco.__version__}; offsets in use: " + ", ".join(
        f"{k}={v}" for k, v in (("warning", D_WARNING), ("time", D_TIME), *_DATA_POINTERS.items(),
                                ("nuserdata", M_NUSERDATA))))
    for field, found in scan_offsets().items():
        print(f"{field}: {found}")
