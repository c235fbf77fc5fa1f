"""MLP policies whose parameters are one flat `float32 [num_params]` genome.

The genome lays out each layer's weight matrix `[fan_in, fan_out]` (row-major) followed by its bias `[fan_out]`,
layer after layer. The GA only ever sees the flat `[pop, num_params]` population; this module owns the mapping
between that tensor and the network's layers.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Optional, Union

import numpy as np

import jax
import jax.numpy as jnp

from evojax_rl import schema
from evojax_rl.schema import setting

ACTIVATIONS: dict[str, Callable[[jax.Array], jax.Array]] = {
    "tanh": jnp.tanh,
    "relu": jax.nn.relu,
    "elu": jax.nn.elu,
    "gelu": jax.nn.gelu,
    "sigmoid": jax.nn.sigmoid,
    "identity": lambda x: x,
}


@dataclasses.dataclass(frozen=True)
class PolicySpec:
    """Shape of a policy network and how its output becomes an action.

    Attributes:
      obs_size: input size.
      hidden: hidden layer widths, e.g. (16,) or (64, 64); () is a linear policy.
      action_size: number of discrete actions (logits) or the continuous action's dimension.
      discrete: True: action = argmax of the logits (int32). False: action = low + (tanh(out) + 1) / 2 * (high - low).
      action_low, action_high: the continuous action's bounds (unused for discrete).
      activation: a key of `ACTIVATIONS` for the hidden layers.
      obs_low, obs_high: optional `[obs_size]` typical range of each observation entry; when given, the network
        sees `(obs - mid) / half_width` instead of raw observations, so every input is O(1) whatever its units
        (MountainCar's velocity is ~0.07: raw, it needs weights ~100x larger than the position's).
    """

    obs_size: int
    hidden: tuple[int, ...] = setting((16,), "policy.hidden", "hidden layer widths ([]: a linear policy)", low=1,
                                      required=True)
    action_size: int
    discrete: bool
    action_low: float = -1.0
    action_high: float = 1.0
    activation: str = setting("tanh", "policy.activation", "hidden activation", choices=tuple(ACTIVATIONS))
    obs_low: Optional[tuple[float, ...]] = None
    obs_high: Optional[tuple[float, ...]] = None

    def __post_init__(self):
        schema.check(self)

    @property
    def layer_sizes(self) -> tuple[int, ...]:
        """Widths of every layer, input to output: `(obs_size, *hidden, action_size)`."""
        return (self.obs_size, *self.hidden, self.action_size)

    @property
    def num_params(self) -> int:
        """Genes of a genome: every layer's weights and biases."""
        sizes = self.layer_sizes
        return sum(fan_in * fan_out + fan_out for fan_in, fan_out in zip(sizes[:-1], sizes[1:]))

    def to_dict(self) -> dict:
        """The spec as JSON-able values (saved in `champion.npz`)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "PolicySpec":
        """The spec `to_dict` wrote."""
        tuples = {k: tuple(d[k]) for k in ("hidden", "obs_low", "obs_high") if d.get(k) is not None}
        return cls(**{**d, **tuples})

    def normalize(self, obs):
        """`obs [..., obs_size]` mapped to O(1) inputs (identity without `obs_low/obs_high`); jnp or NumPy."""
        if self.obs_low is None:
            return obs
        mid = [(lo + hi) / 2 for lo, hi in zip(self.obs_low, self.obs_high)]
        half = [(hi - lo) / 2 for lo, hi in zip(self.obs_low, self.obs_high)]
        return (obs - _float32(obs, mid)) / _float32(obs, half)


def _float32(like, values):
    """`values` as a float32 array of the same library (jnp or NumPy) as `like`."""
    return np.asarray(values, np.float32) if isinstance(like, np.ndarray) else jnp.asarray(values, jnp.float32)


Layers = list[tuple[jax.Array, jax.Array]]


def unflatten(spec: PolicySpec, genomes: jax.Array) -> Layers:
    """Splits `[..., num_params]` genomes into per-layer `(W [..., fan_in, fan_out], b [..., fan_out])`.

    Static slices and reshapes only: no gathers.
    """
    lead = genomes.shape[:-1]
    layers, offset = [], 0
    sizes = spec.layer_sizes
    for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
        w = genomes[..., offset : offset + fan_in * fan_out].reshape(*lead, fan_in, fan_out)
        offset += fan_in * fan_out
        b = genomes[..., offset : offset + fan_out]
        offset += fan_out
        layers.append((w, b))
    return layers


def apply(spec: PolicySpec, layers: Layers, obs: jax.Array) -> jax.Array:
    """Actions of a population for a batch of observations.

    Args:
      layers: `unflatten(spec, population)` for a `[pop, num_params]` population.
      obs: `[pop, batch, obs_size]` observations (agent i sees `obs[i]`).
    Returns:
      `[pop, batch]` int32 actions (discrete) or `[pop, batch, action_size]` float32 actions (continuous).
    """
    act = ACTIVATIONS[spec.activation]
    x = spec.normalize(obs)
    for i, (w, b) in enumerate(layers):
        x = jnp.einsum("pbi,pio->pbo", x, w) + b[:, None, :]
        if i < len(layers) - 1:
            x = act(x)
    return to_action(spec, x)


def to_action(spec: PolicySpec, out: jax.Array) -> jax.Array:
    """Maps the network's last layer `[..., action_size]` to actions (argmax, or tanh scaled to the bounds)."""
    if spec.discrete:
        return jnp.argmax(out, axis=-1).astype(jnp.int32)
    unit = (jnp.tanh(out) + 1.0) / 2.0
    return spec.action_low + unit * (spec.action_high - spec.action_low)


def random_genomes(key: jax.Array, shape: Union[int, tuple[int, ...]], num_params: int, init_scale) -> jax.Array:
    """The paper's random agents: every gene uniform in [-init_scale, init_scale]; `[*shape, num_params]` float32."""
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    return jax.random.uniform(key, (*shape, num_params), jnp.float32, -1.0, 1.0) * init_scale
