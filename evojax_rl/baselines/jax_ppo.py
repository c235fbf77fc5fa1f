"""PPO on our own JAX env, the whole training one jitted program: rejax's PPO (PureJaxRL-style) through the
gymnax face of `envs`, with rl-baselines3-zoo's PPO hyperparameters for the env translated to rejax's names.

So the comparison with Stable-Baselines3's PPO is the same algorithm and settings, vectorised: `n_envs`,
`n_steps`, `batch_size` (as rejax's minibatch count), `n_epochs`, `gamma`, `gae_lambda`, `clip_range`, `ent_coef`,
`vf_coef`, `max_grad_norm`, `normalize` (observations and rewards) and SB3's default network (64 x 64, tanh).
rejax has no learning-rate or clip schedule: a zoo `lin_X` is taken as the constant X. Evaluations run inside the
program (`eval_episodes` episodes of our env, rejax's `evaluate`) every `budget / evals` env steps; a host callback
stamps the time before and after each, so `wall_s` counts training only and neither compilation nor evaluation.
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from evojax_rl.baselines import Curve, first_reached, reward_threshold

SB3_PPO_DEFAULTS = dict(n_envs=1, n_steps=2048, batch_size=64, n_epochs=10, gamma=0.99, gae_lambda=0.95,
                        clip_range=0.2, ent_coef=0.0, vf_coef=0.5, max_grad_norm=0.5, learning_rate=3e-4)


def zoo_hyperparams(algo: str, env_id: str) -> dict:
    """rl-baselines3-zoo's hyperparameters for `algo` on `env_id`, as its YAML file gives them. The file is read
    without importing rl_zoo3, whose import replaces Gymnasium's `TimeLimit` wrapper (`sb3.py`)."""
    import importlib.util
    from pathlib import Path

    import yaml

    package = Path(importlib.util.find_spec("rl_zoo3").submodule_search_locations[0])
    table = yaml.safe_load((package / "hyperparams" / f"{algo}.yml").read_text())
    if env_id not in table:
        raise ValueError(f"ENV_ID: rl-baselines3-zoo has no {algo} hyperparameters for {env_id!r}")
    return dict(table[env_id])


def _constant(value) -> float:
    """A zoo schedule (`lin_0.001`) or number as the number it starts from."""
    return float(value.split("_")[1]) if isinstance(value, str) else float(value)


def rejax_config(env_id: str) -> dict:
    """The zoo's PPO settings for `env_id` as `rejax.PPO.create` keywords (without the env)."""
    zoo = {**SB3_PPO_DEFAULTS, **zoo_hyperparams("ppo", env_id)}
    num_envs, num_steps = int(zoo["n_envs"]), int(zoo["n_steps"])
    return dict(
        total_timesteps=int(float(zoo["n_timesteps"])), num_envs=num_envs, num_steps=num_steps,
        num_minibatches=max(num_envs * num_steps // int(zoo["batch_size"]), 1), num_epochs=int(zoo["n_epochs"]),
        gamma=float(zoo["gamma"]), gae_lambda=float(zoo["gae_lambda"]), clip_eps=_constant(zoo["clip_range"]),
        ent_coef=float(zoo["ent_coef"]), vf_coef=float(zoo["vf_coef"]), max_grad_norm=float(zoo["max_grad_norm"]),
        learning_rate=_constant(zoo["learning_rate"]), normalize_observations=bool(zoo.get("normalize", False)),
        normalize_rewards=bool(zoo.get("normalize", False)),
        agent_kwargs=dict(activation="tanh", hidden_layer_sizes=(64, 64)))


def _rejax_env(env_id: str):
    """Our gymnax face (`envs.gymnax_face.GymnaxEnv`) with gymnax's own space classes, by which rejax tells
    discrete from continuous actions."""
    import envs
    from envs.gymnax_face import GymnaxEnv
    from gymnax.environments import spaces

    class RejaxEnv(GymnaxEnv):
        def action_space(self, params=None):
            space = super().action_space(params)
            return spaces.Discrete(space.n) if self.env.discrete else spaces.Box(space.low, space.high, space.shape)

        def observation_space(self, params=None):
            space = super().observation_space(params)
            return spaces.Box(space.low, space.high, space.shape)

    return RejaxEnv(envs.make(env_id))


def train(env_id: str, seed: int = 0, evals: int = 25, eval_episodes: int = 16, gym_episodes: int = 100,
          budget: int = 0) -> Curve:
    """Trains rejax's PPO on our JAX `env_id`; `budget` > 0 replaces the zoo's `n_timesteps`."""
    import gymnasium
    import jax
    import jax.numpy as jnp
    from jax.experimental import io_callback
    from rejax import PPO
    from rejax.evaluate import evaluate

    from evojax_rl.deploy import play

    env = _rejax_env(env_id)
    config = rejax_config(env_id)
    if budget:
        config["total_timesteps"] = budget
    per_iteration = config["num_envs"] * config["num_steps"]
    config["eval_freq"] = max(config["total_timesteps"] // evals // per_iteration, 1) * per_iteration
    stamps = []

    def stamp(step, _):
        stamps.append((int(step), time.perf_counter()))

    def eval_callback(algo, ts, rng):
        io_callback(stamp, None, ts.global_step, jnp.int32(0), ordered=True)
        lengths, returns = evaluate(algo.make_act(ts), rng, env, env.default_params, eval_episodes,
                                    env.env.time_limit)
        # The second stamp takes the evaluation's lengths, so it cannot run before the evaluation ends.
        io_callback(stamp, None, ts.global_step, jnp.sum(lengths), ordered=True)
        return returns.mean()

    algo = PPO.create(env=env, env_params=env.default_params, **config).replace(eval_callback=eval_callback)
    threshold = reward_threshold(env_id)
    t0 = time.perf_counter()
    compiled = jax.jit(algo.train).lower(jax.random.key(seed)).compile()
    compile_s = time.perf_counter() - t0
    ts, scores = jax.block_until_ready(compiled(jax.random.key(seed)))
    env_steps, wall_s, eval_seconds = [], [], 0.0
    for (step, before), (_, after) in zip(stamps[0::2], stamps[1::2]):
        env_steps.append(step)
        wall_s.append(before - stamps[0][1] - eval_seconds)
        eval_seconds += after - before
    score = [float(s) for s in np.ravel(np.asarray(scores))]
    steps, seconds = first_reached(env_steps, wall_s, [s >= threshold for s in score])

    act, key, step = jax.jit(algo.make_act(ts)), jax.random.key(seed), itertools.count()

    def policy(obs):  # rejax's policy samples its action, as its own evaluation does
        return np.asarray(act(jnp.asarray(obs, jnp.float32), jax.random.fold_in(key, next(step))))

    gym_env = gymnasium.make(env_id)
    try:
        returns = [play(gym_env, policy, seed + 20_000 + i)[0] for i in range(gym_episodes)]
    finally:
        gym_env.close()
    return Curve(method="jax-ppo", env_id=env_id, seed=seed, parallel=config["num_envs"],
                 budget=config["total_timesteps"], threshold=threshold, env_steps=env_steps, wall_s=wall_s,
                 score=score, steps_to_threshold=steps, wall_to_threshold=seconds, gym_mean=float(np.mean(returns)),
                 gym_std=float(np.std(returns)), gym_episodes=gym_episodes, compile_s=compile_s)
