"""`mujoco.mjx`, imported without its mesh module, which the hopper's models (no mesh geoms) never use.

`mujoco.mjx` imports its mesh-collision module at its start (`mujoco.mjx._src.mesh`, with trimesh and
scipy.spatial): about half a second of every process that runs the engine. While `mujoco.mjx` imports
here, that module is a stand-in in `sys.modules` which imports the real one at its first attribute read
and answers from it; the stand-in leaves `sys.modules` as soon as `mujoco.mjx` is in. So a model with
meshes still gets MJX's mesh code (through the stand-in, on first use), and a later `import trimesh` is
untouched. Python's `importlib.util.LazyLoader` cannot do this on Python 3.11: the next `import` of a lazy
module reads its `__spec__` and so loads it.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import sys
import types
from typing import Any

DEFERRED = "mujoco.mjx._src.mesh"
"""MJX's module for mesh and height-field geoms, loaded at its first use instead of with `mujoco.mjx`."""


class Deferred(types.ModuleType):
    """A module that imports the real one of its name at its first attribute read and answers from it."""

    def __getattr__(self, name: str) -> Any:
        if sys.modules.get(self.__name__) is self:
            del sys.modules[self.__name__]
        return getattr(importlib.import_module(self.__name__), name)


def _import_mjx() -> types.ModuleType:
    """`mujoco.mjx` with DEFERRED stood in while it imports (not if it is already imported)."""
    stand_in = None
    if DEFERRED not in sys.modules:
        stand_in = sys.modules[DEFERRED] = Deferred(DEFERRED)
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # mujoco.mjx prints a notice when Warp is absent
            from mujoco import mjx
    finally:
        if stand_in is not None and sys.modules.get(DEFERRED) is stand_in:
            del sys.modules[DEFERRED]
    return mjx


mjx = _import_mjx()
from mujoco.mjx._src import math as mjx_math  # noqa: E402  (after mjx; newton's norms)
from mujoco.mjx._src import solver as mjx_solver  # noqa: E402  (newton: MJX's line search and constraint update)
from mujoco.mjx._src import support  # noqa: E402  (after mjx: mul_m, M(q) v with armature and tendon armature)

__all__ = ["mjx", "mjx_math", "mjx_solver", "support"]
