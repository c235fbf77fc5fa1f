"""The flat-genome MLP: layout, batched forward, and the NumPy policy used for deployment in Gymnasium."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from evojax_rl.deploy import NumpyPolicy
from evojax_rl.policy import ACTIVATIONS, PolicySpec, apply, random_genomes, unflatten


def test_num_params_and_layout():
    spec = PolicySpec(obs_size=4, hidden=(16, 8), action_size=2, discrete=True)
    assert spec.num_params == 4 * 16 + 16 + 16 * 8 + 8 + 8 * 2 + 2
    genome = jnp.arange(spec.num_params, dtype=jnp.float32)
    (w0, b0), _, (w2, b2) = unflatten(spec, genome)
    assert w0.shape == (4, 16) and float(w0[0, 1]) == 1.0 and float(b0[0]) == 64.0
    assert float(b2[-1]) == spec.num_params - 1


@pytest.mark.parametrize("discrete", [True, False])
@pytest.mark.parametrize("activation", sorted(ACTIVATIONS))
def test_numpy_policy_matches_the_jax_forward(discrete, activation):
    spec = PolicySpec(obs_size=8, hidden=(12,), action_size=4 if discrete else 2, discrete=discrete,
                      action_low=-1.0, action_high=1.0, activation=activation,
                      obs_low=tuple([-2.0] * 8), obs_high=tuple([3.0] * 8))
    genomes = random_genomes(jax.random.key(0), 5, spec.num_params, 1.0)
    obs = jax.random.normal(jax.random.key(1), (5, 7, 8)) * 2
    actions = np.asarray(apply(spec, unflatten(spec, genomes), obs))
    for i in range(5):
        policy = NumpyPolicy(spec, np.asarray(genomes[i]))
        for j in range(7):
            got = policy(np.asarray(obs[i, j]))
            if discrete:
                assert got == actions[i, j]
            else:
                np.testing.assert_allclose(got, actions[i, j], atol=1e-5)
                assert np.all(np.abs(got) <= 1.0)


def test_spec_round_trips_through_its_dict():
    spec = PolicySpec(obs_size=2, hidden=(16,), action_size=3, discrete=True, obs_low=(-1.2, -0.07),
                      obs_high=(0.6, 0.07))
    assert PolicySpec.from_dict(spec.to_dict()) == spec


def test_bad_policy_is_refused():
    with pytest.raises(ValueError, match="policy.activation"):
        PolicySpec(obs_size=2, hidden=(4,), action_size=2, discrete=True, activation="swish2")
    with pytest.raises(ValueError, match="policy.hidden"):
        PolicySpec(obs_size=2, hidden=(0,), action_size=2, discrete=True)
