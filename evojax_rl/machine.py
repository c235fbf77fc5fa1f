"""What a run or a benchmark ran on: versions, CPU, devices and processes (summary.json, benchmark results)."""

from __future__ import annotations

import os
import platform
from importlib.metadata import version
from typing import Optional


# XLA's CPU backend runs a while loop's body as thunks, one kernel launch per fused op and iteration, except for a
# loop whose body accesses fewer bytes than a threshold (its cost analysis; `SmallWhileLoopHoistingPass`, set through
# `--xla_backend_extra_options`, default 1,024), which it compiles into one function. LunarLander's solver loops (180
# velocity and up to 60 position iterations over buffers of 16-128 lanes, 40-140 kernels an iteration) are far
# over the default and pay a launch per kernel and iteration. This threshold is above any loop's, so every loop is
# compiled whole: 6 generations of the tuned LunarLander-v3 run (seed 3) ran at 62.9k against 34.3k env-steps/s
# with the same results up to float32 rounding, and CartPole's evaluation as fast as before
# (benchmarks/results_lunar_lander.md, 2026-12-25). Every loop, not only small ones: with 1e6, the same
# computation's loops were compiled either way by its batch size, and two code paths that agree bit for bit
# (`tests/test_lunar_lander_solver.py`) no longer did.
WHOLE_LOOP_BYTES = 10**12


def use_xla_cpu_flags(environ=os.environ, devices: Optional[int] = None) -> None:
    """Sets the XLA flags evojax-rl runs a CPU with in `environ`'s XLA_FLAGS (before jax starts in that process),
    each unless the flags already set it:

    - `devices` XLA CPU devices (`--xla_force_host_platform_device_count`; default one per core), so that the
      population can be sharded over them: XLA runs one device's loop on about one core, so with one device per
      core the rollout uses every core;
    - every while loop compiled into one function (`WHOLE_LOOP_BYTES`; skipped where the flags already set
      `--xla_backend_extra_options`).

    Neither changes a result beyond float32 rounding; on other backends XLA ignores them.
    """
    flags = environ.get("XLA_FLAGS", "")
    wanted = {"--xla_force_host_platform_device_count": str(devices or os.cpu_count() or 1),
              "--xla_backend_extra_options": f"xla_cpu_small_while_loop_byte_threshold={WHOLE_LOOP_BYTES}"}
    added = [f"{flag}={value}" for flag, value in wanted.items() if flag not in flags]
    environ["XLA_FLAGS"] = " ".join([flags, *added]).strip()


def _first_cpu(cpuinfo: str = "/proc/cpuinfo") -> dict[str, str]:
    """The fields of the first processor's block of Linux's /proc/cpuinfo ({} where it cannot be read)."""
    fields = {}
    try:
        with open(cpuinfo) as f:
            for line in f:
                if not line.strip():
                    break
                key, _, value = line.partition(":")
                fields[key.strip()] = value.strip()
    except OSError:
        pass
    return fields


def cpu_model() -> str:
    """The CPU's model name (Linux's /proc/cpuinfo; elsewhere what `platform` knows)."""
    return _first_cpu().get("model name") or platform.processor() or platform.machine()


def cpu_kind(cpuinfo: str = "/proc/cpuinfo") -> str:
    """The CPU's family, model and widest vector instructions, e.g. "family 26 model 2, AVX-512" (Linux's
    /proc/cpuinfo on x86; "" where it says none). XLA compiles for the host CPU, so float32 results can differ in
    the last bits between kinds, and a LunarLander run's trajectory with them: the kind says which runs agree."""
    fields = _first_cpu(cpuinfo)
    if "cpu family" not in fields:
        return ""
    flags = set(fields.get("flags", "").split())
    vector = next((name for flag, name in (("avx512f", "AVX-512"), ("avx2", "AVX2"), ("avx", "AVX"))
                   if flag in flags), "SSE")
    return f"family {fields['cpu family']} model {fields.get('model', '?')}, {vector}"


def describe(devices: Optional[list] = None) -> dict:
    """Versions, CPU (model and `cpu_kind`), cores and the devices used (default: every local device), with a
    one-line `summary`."""
    import jax

    devices = list(jax.local_devices()) if devices is None else devices
    info = {"jax": jax.__version__, "jaxlib": version("jaxlib"), "backend": jax.default_backend(),
            "devices": len(devices), "device_kind": devices[0].device_kind, "processes": jax.process_count(),
            "cpu": cpu_model(), "cpu_kind": cpu_kind(), "cores": os.cpu_count()}
    kind = f" ({info['cpu_kind']})" if info["cpu_kind"] else ""
    info["summary"] = (f"{info['cpu']}{kind}, {info['cores']} cores, jax {info['jax']} ({info['backend']}, "
                       f"{info['devices']} x {info['device_kind']})")
    return info
