"""The hopper: design parameters, MJCF, batched MJX engine, native MuJoCo and thesis reference engines.

Importing this package before JAX splits the CPU into one XLA host device per core (unless XLA_FLAGS
already sets a device count, or HOPSWEEP_HOST_DEVICES names one) so the engine's batch uses every core.
"""

import os
import sys

if "jax" not in sys.modules and "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
    _n = int(os.environ.get("HOPSWEEP_HOST_DEVICES", "0")) or (os.cpu_count() or 1)
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={_n}"
    ).strip()

from mjx_model.controller import Controller  # noqa: E402
from mjx_model.params import Design, DesignError  # noqa: E402

__all__ = ["Controller", "Design", "DesignError"]
