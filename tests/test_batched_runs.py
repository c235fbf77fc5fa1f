"""`evojax_rl.batched_runs`: many whole GA runs as one program, split over the devices."""

import jax
import jax.numpy as jnp
import numpy as np

import envs
from evojax_rl import batched_runs
from evojax_rl.evaluation import EvalConfig, Task
from evojax_rl.ga import GAConfig, GAParams
from evojax_rl.policy import PolicySpec


def test_runs_split_over_devices_a_generation_at_a_time_match_one_scanned_batch():
    """Three runs (padded to four) on the suite's two devices, called a generation at a time, give the series of
    one plain vmapped batch of whole scanned runs, and `on_generation` hears every generation in order."""
    config = GAConfig(policy=PolicySpec(4, (4,), 2, True), pop_size=8, generations=3, elites=2)
    start, advance = batched_runs.whole_run(config, EvalConfig(), Task(envs.make("CartPole-v1")))
    keys = jax.random.split(jax.random.key(0), 3)
    params = jax.tree.map(lambda x: jnp.full((3,), x, jnp.float32), GAParams())
    params = params.replace(mutation_rate=jnp.array([0.05, 0.1, 0.4]))
    heard = []
    sharded = batched_runs.run_batch((start, advance), keys, params, 3, on_generation=heard.append)
    assert heard == [1, 2, 3]

    def scanned(key, p):  # the whole run as one program
        return jax.lax.scan(lambda state, _: advance(state, p), start(key, p), None, length=3)[1]

    plain = jax.device_get(jax.jit(jax.vmap(scanned))(keys, params))
    assert jax.device_count() == 2 and sharded["mean"].shape == (3, 3)
    assert sharded["frontier_low"].shape == plain["frontier_low"].shape == (3, 3, 4)
    for name in ("best", "mean", "variance", "real_steps"):
        np.testing.assert_allclose(sharded[name], plain[name], rtol=1e-6)
