"""What a run or a benchmark ran on: versions, CPU, devices and processes (summary.json, benchmark results)."""

from __future__ import annotations

import os
import platform
from importlib.metadata import version
from typing import Optional


def use_all_cpu_cores(environ=os.environ) -> None:
    """Exposes one XLA CPU device per core in `environ`'s XLA_FLAGS (before jax starts in that process), unless
    the flags already set a count, so the population can be sharded over them.

    XLA runs one device's loop on about one core; with one device per core the rollout uses every core.
    """
    flag = "--xla_force_host_platform_device_count"
    if flag not in environ.get("XLA_FLAGS", ""):
        environ["XLA_FLAGS"] = f"{environ.get('XLA_FLAGS', '')} {flag}={os.cpu_count() or 1}".strip()


def cpu_model() -> str:
    """The CPU's model name (Linux's /proc/cpuinfo; elsewhere what `platform` knows)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def describe(devices: Optional[list] = None) -> dict:
    """Versions, CPU, cores and the devices used (default: every local device), with a one-line `summary`."""
    import jax

    devices = list(jax.local_devices()) if devices is None else devices
    info = {"jax": jax.__version__, "jaxlib": version("jaxlib"), "backend": jax.default_backend(),
            "devices": len(devices), "device_kind": devices[0].device_kind, "processes": jax.process_count(),
            "cpu": cpu_model(), "cores": os.cpu_count()}
    info["summary"] = (f"{info['cpu']}, {info['cores']} cores, jax {info['jax']} ({info['backend']}, "
                       f"{info['devices']} x {info['device_kind']})")
    return info
