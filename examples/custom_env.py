"""Your own JAX env, evolved with the library: implement `envs.core.Env` (two pure functions and a description).

The task: a cart on a line must reach the origin and stop there. The state is position and velocity; each step
the agent pushes left, not at all, or right; the reward is minus the distance to the origin, and the episode
ends once the cart rests within 0.05 of it (or after 200 steps). Written for one agent, as every env is: the GA
batches it with `jax.vmap`.

    python examples/custom_env.py
"""

import chex
import jax
import jax.numpy as jnp

from envs.core import Env
from envs.spaces import Discrete
from evojax_rl import evolve, ga
from evojax_rl.evaluation import EvalConfig
from evojax_rl.policy import PolicySpec


@chex.dataclass(frozen=True)
class Params:
    max_steps: int = 200  # the time limit (`Env.time_limit`)
    dt: float = 0.1  # seconds per step
    force: float = 1.0  # acceleration of a push (units/s^2)


@chex.dataclass(frozen=True)
class State:
    x: jax.Array  # position
    v: jax.Array  # velocity
    t: jax.Array  # steps taken


def reset(key, params: Params):
    x = jax.random.uniform(key, (), jnp.float32, -2.0, 2.0)
    state = State(x=x, v=jnp.float32(0.0), t=jnp.int32(0))
    return jnp.stack([state.x, state.v]), state


def step(key, state: State, action, params: Params):
    del key  # the dynamics are deterministic
    v = state.v + (action.astype(jnp.float32) - 1.0) * params.force * params.dt
    x = state.x + v * params.dt
    state = State(x=x, v=v, t=state.t + 1)
    terminated = (jnp.abs(x) < 0.05) & (jnp.abs(v) < 0.05)
    truncated = state.t >= params.max_steps
    return jnp.stack([x, v]), state, -jnp.abs(x), terminated, truncated


REACH = Env(env_id="Reach-v0", reset=reset, step=step, default_params=Params(), obs_size=2,
            action_space=Discrete(3), time_limit=200, reward_threshold=-10.0, obs_low=(-2.0, -1.0),
            obs_high=(2.0, 1.0))


def main(pop: int = 512, generations: int = 20, seed: int = 0) -> float:
    """Evolves a controller for the task; returns its mean return over 100 fresh episodes."""
    config = ga.GAConfig(policy=PolicySpec(obs_size=2, hidden=(8,), action_size=3, discrete=True,
                                           obs_low=REACH.obs_low, obs_high=REACH.obs_high),
                         pop_size=pop, generations=generations)
    result = evolve(REACH, config, ga.GAParams(mutation_rate=0.2, mutation_sigma=0.2), evaluation=EvalConfig(
        episodes=4, common_episodes=False), seed=seed, progress_fn=lambda g, m: print(f"generation {g}: best "
                                                                                      f"{m['best']:.1f}"))
    print(f"champion: {result.champion_score:.1f} ± {result.champion_std:.1f} over 100 episodes (a random start "
          f"scores about {result.history[0]['mean']:.0f})")
    return result.champion_score


if __name__ == "__main__":
    main()
