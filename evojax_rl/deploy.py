"""Running an evolved genome outside JAX: a NumPy policy and evaluation in Gymnasium's own env.

This is how users deploy, and how we check that a policy trained in the JAX env scores the same in Gymnasium.
"""

from __future__ import annotations

import math
from typing import Callable, Optional

import numpy as np

from evojax_rl.policy import PolicySpec, unflatten

NUMPY_ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "tanh": np.tanh,
    "relu": lambda x: np.maximum(x, 0.0),
    "elu": lambda x: np.where(x > 0, x, np.expm1(np.minimum(x, 0.0))),
    # jax.nn.gelu's default (tanh approximation)
    "gelu": lambda x: 0.5 * x * (1.0 + np.tanh(math.sqrt(2.0 / math.pi) * (x + 0.044715 * x**3))),
    "sigmoid": lambda x: 1.0 / (1.0 + np.exp(-x)),
    "identity": lambda x: x,
}


class NumpyPolicy:
    """`policy(obs [obs_size]) -> action` for one genome, in float32 NumPy (same layout as `evojax_rl.policy`)."""

    def __init__(self, spec: PolicySpec, genome: np.ndarray):
        self.spec = spec
        self.layers = unflatten(spec, np.asarray(genome, np.float32))
        self.activation = NUMPY_ACTIVATIONS[spec.activation]

    def __call__(self, obs: np.ndarray):
        x = self.spec.normalize(np.asarray(obs, np.float32))
        for i, (w, b) in enumerate(self.layers):
            x = x @ w + b
            if i < len(self.layers) - 1:
                x = self.activation(x)
        if self.spec.discrete:
            return int(np.argmax(x))
        unit = (np.tanh(x) + 1.0) / 2.0
        return (self.spec.action_low + unit * (self.spec.action_high - self.spec.action_low)).astype(np.float32)


def play(env, policy: Callable[[np.ndarray], object], seed: int,
         on_frame: Optional[Callable[[np.ndarray], None]] = None) -> tuple[float, int]:
    """Plays one episode of `policy` in the Gymnasium env `env`, reset with `seed`: (return, steps).

    `on_frame` (for an env made with `render_mode="rgb_array"`) gets `env.render()`, uint8 `[height, width, 3]`,
    after the reset and after every step: steps + 1 frames.
    """
    obs, _ = env.reset(seed=seed)
    if on_frame is not None:
        on_frame(env.render())
    total, steps, done = 0.0, 0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(policy(obs))
        total += float(reward)  # in float64 whatever the reward's dtype (float32 + a Python float stays float32)
        steps += 1
        done = terminated or truncated
        if on_frame is not None:
            on_frame(env.render())
    return total, steps


def gym_returns(env_id: str, spec: PolicySpec, genome: np.ndarray, episodes: int, seed: int = 0) -> np.ndarray:
    """Returns `[episodes]` of the genome in `gymnasium.make(env_id)`, episode i reset with seed `seed + i`."""
    import gymnasium

    policy = NumpyPolicy(spec, genome)
    env = gymnasium.make(env_id)
    try:
        return np.array([play(env, policy, seed + i)[0] for i in range(episodes)])
    finally:
        env.close()
