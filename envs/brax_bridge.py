"""Brax, both ways: Brax environments as our tasks (`make("brax:hopper")`), and our tasks as `brax.envs.Env`
(`to_brax("LunarLander-v3")`), so Brax's wrappers and training code accept them.

Brax is an optional extra (`pip install "evojax-rl[brax]"`): it is imported only here, on first use.

Brax as a task. A Brax env is `reset(rng) -> State` / `step(State, action) -> State` with `done` a float. The
task wraps its state with a step counter, so the time limit (Brax's usual episode length, 1000 steps) is a
truncation, as Gymnasium's `TimeLimit` makes it, and `done` a termination. Actions are Brax's `[-1, 1]` box.
The physics backend is Brax's choice per name (`brax:hopper@generalized` picks another): the default is
`spring`, measured the fastest on a CPU (hopper 60-70k env-steps/s at batch 256-1024 on one device, against
9k for `generalized` and 2.5k for `mjx`). Observations have no typical range: the policy sees them unscaled
(`obs_low`/`obs_high` are -1/1).

Ours as Brax. `State.pipeline_state` holds our env state, `State.info["rng"]` the key of the next step (our
steps may draw noise; Brax's `step` takes no key). Reward and done are float32 arrays, never weakly typed, so a
jitted step compiles once. Discrete tasks take Brax's action vector as logits: the action is its argmax.
"""

from __future__ import annotations

import contextlib
import functools
import io
from typing import Any

import chex
import jax
import jax.numpy as jnp

from envs.core import Env
from envs.spaces import Box

PREFIX = "brax:"
DEFAULT_BACKEND = "spring"
EPISODE_LENGTH = 1000  # Brax's training default
# The return at which a task counts as solved: Gymnasium's reward_threshold for its MuJoCo counterpart (v5), which
# has the same 1000-step episodes; the other tasks have none (Gymnasium gives none, or over other lengths).
THRESHOLDS = {"inverted_pendulum": 950.0, "inverted_double_pendulum": 9100.0, "hopper": 3800.0, "ant": 6000.0,
              "halfcheetah": 4800.0, "swimmer": 360.0}


@functools.cache
def _brax_envs():
    """`brax.envs`, imported quietly (mujoco prints to stdout when an optional GPU backend is missing)."""
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            from brax import envs as brax_envs
    except ImportError:
        raise ValueError("env_id: Brax tasks need Brax; install it with pip install \"evojax-rl[brax]\"") from None
    return brax_envs


@chex.dataclass(frozen=True)
class Params:
    """The task's parameters: its time limit."""
    max_steps: int = EPISODE_LENGTH  # the time limit (steps)


@chex.dataclass(frozen=True)
class State:
    """A Brax task's state: Brax's own and the steps taken."""
    brax: Any  # the Brax env's State
    t: jax.Array  # int32, steps taken


def names() -> list[str]:
    """The Brax tasks `make` accepts (without the prefix)."""
    return sorted(_brax_envs()._envs)  # Brax's registry (it has no public listing)


@functools.cache
def make(env_id: str) -> Env:
    """Our `Env` for `brax:NAME` or `brax:NAME@BACKEND`; ValueError naming what is allowed for a bad one."""
    name, _, backend = env_id[len(PREFIX):].partition("@")
    backend = backend or DEFAULT_BACKEND
    allowed = names()
    if name not in allowed:
        raise ValueError(f"env_id: unknown Brax task {name!r}; allowed: {', '.join(PREFIX + n for n in allowed)}")
    backends = ("spring", "positional", "generalized", "mjx")
    if backend not in backends:
        raise ValueError(f"env_id: unknown Brax backend {backend!r}; allowed: {', '.join(backends)}")
    with contextlib.redirect_stdout(io.StringIO()):
        env = _brax_envs().get_environment(name, backend=backend)

    def reset(key, params: Params):
        state = env.reset(key)
        return state.obs, State(brax=state, t=jnp.int32(0))

    def step(key, state: State, action, params: Params):
        del key  # Brax's dynamics draw no noise
        brax_state = env.step(state.brax, action)
        t = state.t + 1
        return (brax_state.obs, State(brax=brax_state, t=t), jnp.asarray(brax_state.reward, jnp.float32),
                brax_state.done > 0, t >= params.max_steps)

    size = env.observation_size
    return Env(env_id=env_id, reset=reset, step=step, default_params=Params(), obs_size=size,
               action_space=Box(dim=env.action_size, low=-1.0, high=1.0), time_limit=EPISODE_LENGTH,
               reward_threshold=THRESHOLDS.get(name, float("inf")), obs_low=(-1.0,) * size, obs_high=(1.0,) * size)


def to_brax(env: Env | str):
    """`env` (one of ours, or its id) as a `brax.envs.Env`."""
    from envs.registry import make as make_env

    env = make_env(env) if isinstance(env, str) else env
    base = _brax_envs().Env
    brax_state = _brax_envs().State
    discrete = env.discrete
    params = env.default_params

    class Ours(base):
        def reset(self, rng):
            k_reset, k_next = jax.random.split(rng)
            obs, state = env.reset(k_reset, params)
            zero = jnp.zeros((), jnp.float32)
            return brax_state(pipeline_state=state, obs=obs, reward=zero, done=zero, metrics={},
                              info={"rng": k_next})

        def step(self, state, action):
            k_step, k_next = jax.random.split(state.info["rng"])
            action = jnp.argmax(action).astype(jnp.int32) if discrete else action
            obs, inner, reward, terminated, truncated = env.step(k_step, state.pipeline_state, action, params)
            done = (terminated | truncated).astype(jnp.float32)
            return state.replace(pipeline_state=inner, obs=obs, reward=jnp.asarray(reward, jnp.float32),
                                 done=done, info={**state.info, "rng": k_next})

        @property
        def observation_size(self) -> int:
            return env.obs_size

        @property
        def action_size(self) -> int:
            return env.action_space.n if discrete else env.action_space.dim

        @property
        def backend(self) -> str:
            return "evojax-rl"

    Ours.__name__ = Ours.__qualname__ = f"Brax{env.env_id.split('-')[0]}"
    return Ours()
