"""evojax-rl: a genetic algorithm that evolves neural-network policies for RL tasks, vectorised in JAX.

    import evojax_rl as ejr
    config, params, evaluation, termination = ejr.settings.build(ejr.settings.resolve("CartPole-v1"),
                                                                 envs.make("CartPole-v1"))
    result = ejr.evolve("CartPole-v1", config, params, termination, evaluation=evaluation)

Submodules load on first use, so that importing the package (e.g. for the CLI) does not start jax before the CLI
has chosen its XLA flags.
"""

import importlib

_LAZY = {
    "evolve": ("evojax_rl.trainer", "evolve"),
    "Result": ("evojax_rl.trainer", "Result"),
    "GAConfig": ("evojax_rl.ga", "GAConfig"),
    "GAParams": ("evojax_rl.ga", "GAParams"),
    "GAState": ("evojax_rl.ga", "GAState"),
    "init": ("evojax_rl.ga", "init"),
    "ask": ("evojax_rl.ga", "ask"),
    "tell": ("evojax_rl.ga", "tell"),
    "EvalConfig": ("evojax_rl.evaluation", "EvalConfig"),
    "Task": ("evojax_rl.evaluation", "Task"),
    "generation_step": ("evojax_rl.generation", "generation_step"),
    "Termination": ("evojax_rl.trainer", "Termination"),
    "PolicySpec": ("evojax_rl.policy", "PolicySpec"),
    "evaluate": ("evojax_rl.rollout", "evaluate"),
}
_SUBMODULES = ("deploy", "episode_queue", "evaluation", "fitness", "ga", "generation", "hosts", "lanes", "operators",
               "policy", "programs", "rollout", "run_dir", "schedules", "schema", "settings", "trainer")

__all__ = [*_LAZY, *_SUBMODULES]


def __getattr__(name):
    if name in _LAZY:
        module, attr = _LAZY[name]
        return getattr(importlib.import_module(module), attr)
    if name in _SUBMODULES:
        return importlib.import_module(f"evojax_rl.{name}")
    raise AttributeError(f"module 'evojax_rl' has no attribute {name!r}")
