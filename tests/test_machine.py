"""The XLA flags evojax-rl runs a CPU with (`evojax_rl.machine.use_xla_cpu_flags`)."""

import os

import jax
import jax.numpy as jnp

from evojax_rl.machine import WHOLE_LOOP_BYTES, cpu_kind, use_xla_cpu_flags


def test_flags_are_added_once_and_a_users_own_are_kept():
    environ = {}
    use_xla_cpu_flags(environ)
    assert f"--xla_force_host_platform_device_count={os.cpu_count()}" in environ["XLA_FLAGS"]
    assert f"xla_cpu_small_while_loop_byte_threshold={WHOLE_LOOP_BYTES}" in environ["XLA_FLAGS"]
    once = environ["XLA_FLAGS"]
    use_xla_cpu_flags(environ)
    assert environ["XLA_FLAGS"] == once
    mine = {"XLA_FLAGS": "--xla_force_host_platform_device_count=3 --xla_backend_extra_options=mine=1"}
    use_xla_cpu_flags(mine)
    assert mine["XLA_FLAGS"] == "--xla_force_host_platform_device_count=3 --xla_backend_extra_options=mine=1"


def test_a_loop_over_megabytes_is_compiled_into_one_function():
    """The suite runs with the CLI's flags (tests/conftest.py): a loop whose body reads 4 MB, far over XLA's
    default threshold of 1,024 bytes, is compiled whole (a call XLA marks as small), not as thunks."""
    loop = jax.jit(lambda x: jax.lax.fori_loop(0, 180, lambda i, c: jnp.sin(c) * 0.5 + x, x))
    compiled = loop.lower(jnp.ones(1_000_000, jnp.float32)).compile().as_text()
    assert 'xla_cpu_small_call="true"' in compiled


def test_cpu_kind_names_family_model_and_vector_width(tmp_path):
    """What tells two machines of one model name apart for XLA: family, model and the widest vector extension."""
    block = "processor\t: {n}\nmodel name\t: AMD EPYC\ncpu family\t: {family}\nmodel\t\t: 2\nflags\t\t: {flags}\n"
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text(block.format(n=0, family=26, flags="fpu sse4_2 avx avx2 fma avx512f avx512bw") + "\n"
                       + block.format(n=1, family=99, flags="fpu"))
    assert cpu_kind(str(cpuinfo)) == "family 26 model 2, AVX-512"  # the first processor's block
    cpuinfo.write_text(block.format(n=0, family=25, flags="fpu sse4_2 avx avx2 fma"))
    assert cpu_kind(str(cpuinfo)) == "family 25 model 2, AVX2"
    cpuinfo.write_text("processor\t: 0\nCPU implementer\t: 0x41\nFeatures\t: fp asimd\n")  # arm64: no family
    assert cpu_kind(str(cpuinfo)) == "" and cpu_kind(str(tmp_path / "missing")) == ""
