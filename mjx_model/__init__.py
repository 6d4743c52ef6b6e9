"""The hopper: design parameters, MJCF, batched MJX engine, native MuJoCo and thesis reference engines.

Importing this package changes no JAX or XLA setting; `mjx_model.runtime.configure()` does, once, for
the process (float64, one XLA host device per core).
"""

from mjx_model.controller import Controller
from mjx_model.params import Design, DesignError

__all__ = ["Controller", "Design", "DesignError"]
