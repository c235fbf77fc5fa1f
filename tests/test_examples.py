"""Every example in examples/ runs, at a small size, and does what it says."""

import importlib.util
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_example_is_tested():
    tested = {"black_box_fitness", "scan_evolution", "vmapped_params", "custom_env", "brax_task"}
    assert {p.stem for p in EXAMPLES.glob("*.py")} == tested


def test_black_box_fitness_finds_the_rastrigin_minimum():
    assert _load("black_box_fitness").main() < 0.01  # the example as it ships; random agents start above 50


def test_scan_evolution_is_one_program_that_learns():
    best = np.asarray(_load("scan_evolution").main(pop=64, generations=6))
    assert best.shape == (6,) and best[-1] > best[0] and best[-1] >= 200


def test_vmapped_params_runs_are_the_single_runs():
    example = _load("vmapped_params")
    rates = (0.05, 0.4)
    batched = example.main(pop=64, generations=4, rates=rates)
    config, evaluation, task = example.setup(64, 4)
    for i, rate in enumerate(rates):
        alone = jax.jit(lambda p: example.one_run(jax.random.key(0), p, config, evaluation, task, 4))(
            jax.tree.map(lambda x: jnp.float32(x), example.ga.GAParams(mutation_rate=rate, mutation_sigma=0.1)))
        for key in ("best", "real_steps", "mutation_rate"):
            np.testing.assert_array_equal(batched[key][i], alone[key])
        np.testing.assert_allclose(batched["mean"][i], alone["mean"], rtol=1e-6)
    assert not np.array_equal(batched["mean"][0], batched["mean"][1])  # the rates made different runs


def test_custom_env_is_learned():
    assert _load("custom_env").main(pop=256, generations=10) > -60.0  # random agents score in the thousands


@pytest.mark.slow  # compiling Brax's pendulum twice (generation, champion check) takes ~30 s
def test_brax_task_learns():
    pytest.importorskip("brax", reason="the brax extra is not installed")
    # Random agents topple the pendulum in about 10 steps.
    assert _load("brax_task").main(pop=128, generations=4, eval_episodes=8) > 50.0


def test_a_config_names_a_policy_or_a_genome_size():
    from evojax_rl import ga

    with pytest.raises(ValueError, match="either policy"):
        ga.GAConfig(pop_size=8)
    with pytest.raises(ValueError, match="genome_size: 0"):
        ga.GAConfig(genome_size=0, pop_size=8)
    with pytest.raises(ValueError, match="frontier.enabled"):
        ga.GAConfig(genome_size=4, pop_size=8, frontier=True)
