"""Stepstone: continuation methods for adapting simulated walking skills."""

import os as _os
import sys as _sys

__version__ = "0.1.0"

# MuJoCo picks its OpenGL backend when it is imported. On Linux without a display, the
# offscreen renderer (stepstone.render) needs EGL: ask for it where libEGL is installed,
# unless something else was asked for (MUJOCO_GL) or mujoco is already imported (then its
# choice stands). Without libEGL nothing is asked: rendering then says what to install.
if (_sys.platform.startswith("linux") and "MUJOCO_GL" not in _os.environ and "mujoco" not in _sys.modules
        and not _os.environ.get("DISPLAY") and not _os.environ.get("WAYLAND_DISPLAY")):
    import ctypes.util as _ctypes_util

    if _ctypes_util.find_library("EGL"):
        _os.environ["MUJOCO_GL"] = "egl"
