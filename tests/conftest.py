import os

# Two XLA CPU devices (set before jax starts), so the sharded paths run in the suite as they do in the CLI, and the
# CLI's other XLA flags (`evojax_rl.machine.use_xla_cpu_flags`), so the suite compiles what the CLI runs.
os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=2".strip()

from evojax_rl.machine import use_xla_cpu_flags  # noqa: E402

use_xla_cpu_flags()

import tempfile  # noqa: E402

# The CLI caches compiled programs (evojax_rl.compile_cache); the suite's runs use a folder of their own, never the
# user's cache.
os.environ["EVOJAX_RL_COMPILE_CACHE"] = tempfile.mkdtemp(prefix="evojax-rl-test-cache-")

import jax  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture
def key():
    return jax.random.key(0)
