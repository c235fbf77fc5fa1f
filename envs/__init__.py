"""Pure-JAX reinforcement-learning tasks with Gymnasium's ids and semantics.

    import envs
    env = envs.make("CartPole-v1")
    obs, state = env.reset(key, env.default_params)
    obs, state, reward, terminated, truncated = env.step(key, state, action, env.default_params)

Brax tasks are `make("brax:NAME")`, and any of ours is a `brax.envs.Env` through `to_brax` (`envs.brax_bridge`).
Gymnasium's code gets a `gymnasium.vector.VectorEnv` (NumPy in and out) through `to_gymnasium`, gymnax-style JAX
code a gymnax `Environment` through `to_gymnax` (`envs.gymnasium_face`, `envs.gymnax_face`).
This package is self-contained: it never imports `evojax_rl`.
"""

from envs import cartpole, lunar_lander, mountain_car
from envs.brax_bridge import to_brax
from envs.core import Env
from envs.gymnasium_face import to_gymnasium
from envs.gymnax_face import to_gymnax
from envs.registry import make, register, registered
from envs.spaces import Box, Discrete

register("CartPole-v1", cartpole.make)
register("MountainCar-v0", mountain_car.make)
register("LunarLander-v3", lunar_lander.make_discrete)
register("LunarLanderContinuous-v3", lunar_lander.make_continuous)

__all__ = ["Box", "Discrete", "Env", "make", "register", "registered", "to_brax", "to_gymnasium", "to_gymnax"]
