"""The Gymnasium face: a task of `envs` as a `gymnasium.vector.VectorEnv`, NumPy in and out.

    vec = envs.to_gymnasium("LunarLander-v3", num_envs=8)
    obs, infos = vec.reset(seed=0)                        # float32 [8, 8]
    obs, rewards, terminations, truncations, infos = vec.step(vec.action_space.sample())

It follows Gymnasium 1.x's vector API with its default autoreset mode, `AutoresetMode.NEXT_STEP`
(https://farama.org/Vector-Autoreset-Mode): the step after a sub-env terminates or truncates ignores that env's
action, resets it and returns the reset observation with reward 0 and both flags false. Rewards are float64 and the
flags bool, as Gymnasium's `SyncVectorEnv` returns them; truncation comes from the env's own time limit. Each
`step` is one compiled call for all sub-envs (`jax.vmap` inside `jax.jit`).

Gymnasium's own bridge, `gymnasium.envs.functional_jax_env.FunctionalJaxVectorEnv`, is not used as the base: it
takes a `FuncEnv` whose step is split into separate transition / reward / terminal / observation functions (ours
compute all of them in one `step`, and LunarLander's reward comes out of the same contact solve as the next
state), it runs those functions eagerly one after the other rather than as one compiled step, it resets finished
envs with `state.at[indices].set(...)`, which needs the state to be a single array (ours are dataclasses of arrays)
and whose shape changes with the number of finished envs, and it returns JAX arrays with float32 rewards.
"""

from __future__ import annotations

import functools
from typing import Any, Optional, Union

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from envs.core import Env
from envs.registry import make


def to_gymnasium(env: Union[str, Env], num_envs: int) -> "VectorEnv":
    """`num_envs` copies of a task (a registered id or an `Env`) as a Gymnasium vector env; seed it in `reset`."""
    return VectorEnv(make(env) if isinstance(env, str) else env, num_envs)


def _key(seed: Optional[int]) -> jax.Array:
    """A JAX key from a Gymnasium seed (any int >= 0; None draws fresh entropy). NumPy's `SeedSequence` mixes the
    whole integer into the key, where `jax.random.key` without x64 keeps only its low 32 bits."""
    return jax.random.wrap_key_data(jnp.asarray(np.random.SeedSequence(seed).generate_state(2), jnp.uint32))


def _where(mask: jax.Array, a: Any, b: Any) -> Any:
    """Per sub-env select between two batched pytrees: `a` where `mask [num_envs]` is true, else `b`."""
    return jax.tree.map(lambda x, y: jnp.where(mask.reshape(mask.shape + (1,) * (x.ndim - 1)), x, y), a, b)


@functools.lru_cache(maxsize=None)
def _compiled(env: Env):
    """`(reset, step)` of a task, jitted with its default params built in (a call then passes only arrays, half
    the dispatch cost of also passing `Params`); cached per task, so every VectorEnv of it shares the compiles.

    reset(key, num_envs) -> (key, obs float32 [num_envs, obs_size], state): new episodes for all sub-envs.
    step(key, state, ended, action) -> (key, state, obs, reward float32, terminated bool, truncated bool, ended):
      one vector step with next-step autoreset; `ended [num_envs] bool` marks the envs whose last step ended an
      episode (and is returned for the next step). All `[num_envs]` but `obs`.
    """
    params = env.default_params

    def reset(key, num_envs):
        key, sub = jax.random.split(key)
        obs, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(sub, num_envs), params)
        return key, obs, state

    def step(key, state, ended, action):
        num_envs = ended.shape[0]
        key, step_key, reset_key = jax.random.split(key, 3)
        stepped_obs, stepped, reward, terminated, truncated = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
            jax.random.split(step_key, num_envs), state, action, params)

        def restart(stepped_pair):
            fresh = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(reset_key, num_envs), params)
            return _where(ended, fresh, stepped_pair)

        # A real branch (outside vmap): the resets, which cost about a step each, run only on steps where some env
        # starts a new episode.
        obs, state = jax.lax.cond(jnp.any(ended), restart, lambda pair: pair, (stepped_obs, stepped))
        reward = jnp.where(ended, 0.0, reward)
        terminated, truncated = terminated & ~ended, truncated & ~ended
        return key, state, obs, reward, terminated, truncated, terminated | truncated

    return jax.jit(reset, static_argnums=1), jax.jit(step)


class VectorEnv(gymnasium.vector.VectorEnv):
    """`num_envs` copies of one `envs` task behind Gymnasium's vector API (see the module docstring).

    Spaces: `single_observation_space` is `Box(*env.obs_bounds, (obs_size,), float32)`, equal to Gymnasium's for
    the same id; `single_action_space` is `Discrete(n)` or `Box(low, high, (dim,), float32)`;
    `observation_space` / `action_space` batch them (`Box [num_envs, obs_size]`, `MultiDiscrete [num_envs]` or
    `Box [num_envs, dim]`) with `gymnasium.vector.utils.batch_space`.

    Attributes:
      env: the `Env` it runs, with `env.default_params`.
      state: the batched env state (the task's `State`, every leaf `[num_envs, ...]`), None before the first
        `reset`. Public so a caller can inspect it or start the envs from given states (the parity tests inject
        Gymnasium's); it must keep its shapes and dtypes.
    """

    def __init__(self, env: Env, num_envs: int):
        self.env, self.num_envs = env, num_envs
        self.metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}
        low, high = env.obs_bounds
        self.single_observation_space = gymnasium.spaces.Box(np.array(low, np.float32), np.array(high, np.float32),
                                                             dtype=np.float32)
        space = env.action_space
        self.single_action_space = (gymnasium.spaces.Discrete(space.n) if env.discrete else
                                    gymnasium.spaces.Box(space.low, space.high, (space.dim,), np.float32))
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._reset, self._step = _compiled(env)
        self.state = None
        self._key = self._obs = self._ended = None

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        """New episodes; returns `(obs float32 [num_envs, obs_size], {})`.

        `seed` (int >= 0) fixes every later draw, so the same seed and actions give the same episodes; None
        continues the current random stream (fresh entropy on the first reset). `options` may hold Gymnasium's
        `reset_mask` (`bool [num_envs]`): only those envs restart, the others keep their episode and observation.
        """
        super().reset(seed=seed)
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if options:
            raise ValueError(f"options: unsupported keys {sorted(options)}; only 'reset_mask' is accepted")
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ValueError(f"options['reset_mask']: expected a bool array of shape ({self.num_envs},), "
                                 f"got {mask.dtype} {mask.shape}")
            if self.state is None:
                raise ValueError("options['reset_mask']: reset all envs once before resetting some of them")
        if seed is not None or self._key is None:
            self._key = _key(seed)
        self._key, obs, state = self._reset(self._key, self.num_envs)
        if mask is None:
            self._obs, self.state, self._ended = obs, state, jnp.zeros(self.num_envs, bool)
        else:
            self._obs, self.state = _where(jnp.asarray(mask), (obs, state), (self._obs, self.state))
            self._ended = self._ended & ~mask
        return np.array(self._obs), {}

    def step(self, actions):
        """One step of every env with `actions` (`int [num_envs]` or `float [num_envs, dim]`, as `action_space`).

        Returns `(obs float32 [num_envs, obs_size], rewards float64 [num_envs], terminations bool [num_envs],
        truncations bool [num_envs], {})`, with next-step autoreset (module docstring).
        """
        if self.state is None:
            raise RuntimeError("step before reset: call reset() first")
        actions = np.asarray(actions)
        if actions.shape != self.action_space.shape or (self.env.discrete and not self.action_space.contains(actions)):
            raise ValueError(f"actions: expected an element of {self.action_space}, got {actions!r}")
        # NumPy casts and reads: jnp.asarray and jax.device_get would each add 25-35 us to a ~100 us CartPole step.
        action = actions.astype(np.int32 if self.env.discrete else np.float32)
        self._key, self.state, self._obs, reward, terminated, truncated, self._ended = self._step(
            self._key, self.state, self._ended, action)
        return (np.array(self._obs), np.asarray(reward, np.float64), np.array(terminated), np.array(truncated), {})

    def __repr__(self) -> str:
        return f"envs.VectorEnv({self.env.env_id}, num_envs={self.num_envs})"
