"""The hopper: design parameters, MJCF, batched MJX engine, native MuJoCo and thesis reference engines.

Importing this package enables float64 in JAX and, unless JAX's CPU backend has already started, splits
the CPU into one XLA host device per core (HOPSWEEP_HOST_DEVICES overrides the count) so that the engine
can shard a batch over every core: XLA's CPU backend otherwise runs one batch on about one core.
"""

import os

import jax

if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
    try:  # only possible before JAX's CPU backend starts
        _cores = int(os.environ.get("HOPSWEEP_HOST_DEVICES", "0")) or len(os.sched_getaffinity(0))
        jax.config.update("jax_num_cpu_devices", _cores)
    except RuntimeError:
        pass

# float32 state integration gains energy step by step (about 0.5% of the hop energy per hop at a 0.1 ms
# step, growing as the step shrinks); float64 closes the energy balance to 1e-5 J. EngineOptions(precision=
# "float32") trades that accuracy for speed.
jax.config.update("jax_enable_x64", True)

from mjx_model.controller import Controller  # noqa: E402
from mjx_model.params import Design, DesignError  # noqa: E402

__all__ = ["Controller", "Design", "DesignError"]
