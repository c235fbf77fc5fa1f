"""GA operators on the `[pop, D]` population: selection, crossover, mutation, random agents."""

from evojax_rl.operators.crossover import MASKS as CROSSOVERS
from evojax_rl.operators.crossover import crossover
from evojax_rl.operators.immigrants import inject
from evojax_rl.operators.mutation import MUTATORS, mutate, parse_kind
from evojax_rl.operators.selection import SELECTORS, elites, finite_or_worst

__all__ = [
    "CROSSOVERS",
    "MUTATORS",
    "SELECTORS",
    "crossover",
    "elites",
    "finite_or_worst",
    "inject",
    "mutate",
    "parse_kind",
]
