"""The paper's studies as data: which env, which settings, which variants, which measure.

Each `Study` names its base settings (on top of the `paper` preset) and its variants, each a set of overrides.
Variants that differ only in numeric settings (`GAParams`) run as one vmapped batch; the runner groups them.
"""

from __future__ import annotations

import dataclasses
from typing import Any


@dataclasses.dataclass(frozen=True)
class Study:
    """One study of the paper.

    Attributes:
      name: the `evojax-rl experiment NAME`.
      figure: where it stands in the paper.
      env_id: the env the paper used.
      claim: what the paper says it found (quoted or closely paraphrased).
      base: settings overrides shared by every variant (on top of the `paper` preset).
      variants: label -> overrides.
      measure: "mean" (mean fitness per generation), "best", "frontier" (frontier bounds per generation) or
        "variance" (cumulative fitness variance over generations).
    """

    name: str
    figure: str
    env_id: str
    claim: str
    base: dict[str, Any]
    variants: dict[str, dict[str, Any]]
    measure: str = "mean"


STUDIES: dict[str, Study] = {s.name: s for s in [
    Study(
        name="population", figure="Fig. 2", env_id="CartPole-v1",
        claim="As the population size increases the GA performs better: higher average performance of each "
              "generation and more variation among agents.",
        base={"generations": 30},
        variants={f"pop {n}": {"pop": n, "elites": max(2, n // 5), "selection.size": max(2, n // 5)}
                  for n in (10, 25, 50, 100)},
    ),
    Study(
        name="sharing", figure="Fig. 3", env_id="LunarLander-v3",
        claim="Fitness sharing improves performance and prevents early convergence: without it the mean fitness "
              "levels out, with it the mean keeps improving.",
        base={"generations": 60},
        variants={"sharing on": {"sharing.enabled": True}, "sharing off": {"sharing.enabled": False}},
    ),
    Study(
        name="frontier", figure="Fig. 4", env_id="MountainCar-v0",
        claim="The frontier of positions and velocities develops over the generations: the agents explore the "
              "state space and the sparse-reward adaptation works.",
        base={"generations": 40, "frontier.enabled": True, "frontier.weight": 50.0},
        variants={"frontier fitness": {}},
        measure="frontier",
    ),
    Study(
        name="selection", figure="Fig. 5", env_id="CartPole-v1",
        claim="With population 10 for 20 generations, a larger selection size delays convergence and increases "
              "the mean fitness.",
        base={"pop": 10, "generations": 20, "sharing.enabled": False, "immigrants.p_init": 0.0},
        variants={f"select {k}": {"selection.size": k, "elites": k} for k in (2, 4, 6, 8)},
    ),
    Study(
        name="crossover", figure="Sec. IV-E", env_id="LunarLander-v3",
        claim="Any crossover learns far better than none; the kinds learn similarly and no rate in 0.6-0.8 "
              "stands out.",
        base={"generations": 40},
        variants={f"{kind} {rate}": {"crossover.kind": kind, "crossover.rate": rate}
                  for kind in ("single_point", "multi_point", "uniform") for rate in (0.0, 0.4, 0.7, 1.0)},
    ),
    Study(
        name="mutation-type", figure="Fig. 6", env_id="LunarLander-v3",
        claim="At p_m = 0.1 random reset gives the greatest cumulative fitness variance (it alone inserts new "
              "gene values), partly through very poor outliers.",
        base={"generations": 40, "mutation.rate": 0.1},
        variants={kind: {"mutation.kind": kind} for kind in ("swap", "scramble", "inversion", "random_reset")},
        measure="variance",
    ),
    Study(
        name="mutation-rate", figure="Fig. 7", env_id="LunarLander-v3",
        claim="Of four rates for swap mutation, p_m = 0.2 gives the highest performance; low rates converge early "
              "and high rates are erratic.",
        base={"generations": 40, "mutation.kind": "swap"},
        variants={f"p_m {rate}": {"mutation.rate": rate} for rate in (0.05, 0.1, 0.2, 0.4)},
    ),
    Study(
        name="immigrants", figure="Fig. 8", env_id="LunarLander-v3",
        claim="Gaussian and exponential decay beat linear and constant; the best were exponential with p_init 0.2 "
              "and Gaussian with p_init 0.5; p_init 0.8 hurts every decay.",
        base={"generations": 40},
        variants={f"{decay} {p}": {"immigrants.decay": decay, "immigrants.p_init": p,
                                   "immigrants.decay_rate": 0.1 if decay == "exponential" else 0.3}
                  for decay in ("constant", "linear", "exponential", "gaussian") for p in (0.2, 0.5, 0.8)},
    ),
]}
