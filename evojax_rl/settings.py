"""Run settings: the dotted keys of config files, presets and `--set`, with their types, defaults and checks.

A run is described by a flat `{dotted key: value}` mapping (`pop`, `mutation.rate`, ...). It is resolved in
layers, each overriding the one before: the defaults below, the env's tuned preset (`presets/<ENV_ID>.toml`),
a named preset (`--preset`), a config file (`--config`), `--set key=value` pairs, and explicit CLI flags.
`build(settings, env)` turns the resolved mapping into `(GAConfig, GAParams, Termination)`.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any, Optional

from envs.core import Env
from evojax_rl.ga import GAConfig, GAParams, check_params
from evojax_rl.policy import PolicySpec

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

PRESET_DIR = Path(__file__).parent / "presets"


@dataclasses.dataclass(frozen=True)
class Termination:
    """When a run stops (whichever comes first).

    Attributes:
      generations: generation count.
      time_budget: wall-clock seconds for the generation loop (0: none).
      target: stop once the generation's best agent reaches this mean return over `eval_episodes` fresh
        evaluation episodes (None: no target).
      stagnation: stop after this many generations without a new best fitness (0: never).
      eval_episodes: episodes of the target check and of the final champion evaluation.
      candidates: how many of the generation's fittest agents (by training fitness) are re-evaluated on
        `eval_episodes` fresh episodes for those checks, beside the best genome so far.
    """

    generations: int
    time_budget: float = 0.0
    target: Optional[float] = None
    stagnation: int = 0
    eval_episodes: int = 100
    candidates: int = 8


# key: (default, type, help). The GA's own checks (GAConfig / check_params) validate ranges.
FIELDS: dict[str, tuple[Any, type, str]] = {
    "seed": (0, int, "PRNG seed of the run"),
    "pop": (1024, int, "population size"),
    "generations": (100, int, "generations (also the length the schedules decay over)"),
    "episodes": (1, int, "evaluation episodes per agent and generation"),
    "elites": (8, int, "fittest agents carried over unchanged"),
    "policy.hidden": ([16], list, "hidden layer widths"),
    "policy.activation": ("tanh", str, "hidden activation"),
    "policy.init_scale": (1.0, float, "random agents draw genes from U(-s, s)"),
    "policy.normalize_obs": (True, bool, "scale observations by the env's typical ranges"),
    "selection.kind": ("tournament", str, "truncation | tournament | roulette"),
    "selection.size": (64, int, "truncation's breeding pool"),
    "selection.tournament_size": (4, int, "contestants per tournament"),
    "crossover.kind": ("uniform", str, "single_point | multi_point | uniform | random"),
    "crossover.rate": (0.5, float, "probability a parent pair is crossed"),
    "crossover.points": (2, int, "cuts of multi_point crossover"),
    "mutation.kind": ("gaussian", str, "gaussian | random_reset | swap | scramble | inversion, or a+b"),
    "mutation.rate": (0.1, float, "per-gene mutation probability p_m"),
    "mutation.sigma": (0.1, float, "gaussian mutation step"),
    "mutation.decay": ("constant", str, "schedule of p_m and sigma"),
    "mutation.decay_rate": (0.1, float, "decay parameter of that schedule"),
    "immigrants.p_init": (0.0, float, "random-agent probability at the start"),
    "immigrants.decay": ("gaussian", str, "constant | linear | exponential | gaussian"),
    "immigrants.decay_rate": (0.3, float, "decay parameter (gaussian: sigma, exponential: fraction left)"),
    "sharing.enabled": (False, bool, "fitness sharing on/off"),
    "sharing.radius": (0.1, float, "niche radius (RMS per-gene distance)"),
    "sharing.alpha": (1.0, float, "sharing exponent"),
    "sharing.reference": (0, int, "0: exact niche counts; n: estimate against n sampled agents"),
    "frontier.enabled": (False, bool, "frontier exploration bonus on/off"),
    "frontier.weight": (0.0, float, "bonus weight at the start"),
    "frontier.decay": ("constant", str, "schedule of the bonus weight"),
    "frontier.decay_rate": (0.1, float, "decay parameter of that schedule"),
    "horizon.start": (0, int, "0: full episodes; n: episodes cut at n steps at first"),
    "horizon.full_at": (0.5, float, "fraction of the run after which episodes are full length"),
    "eval.chunk": (4096, int, "agents evaluated at once per device"),
    "eval.common_episodes": (True, bool, "all agents of a generation play the same episodes"),
    "eval.compaction": ([8, 8], list, "shrink factors of the running-lane buffer ([]: off)"),
    "eval.skip_done": (False, bool, "step only running lanes (one compilation; for expensive env steps)"),
    "eval.refill": (False, bool, "a lane whose episode ends starts the next queued one (no idle lanes)"),
    "eval.episodes": (100, int, "episodes of the target check and the final evaluation"),
    "eval.candidates": (8, int, "fittest agents re-evaluated for those (with the best genome so far)"),
    "termination.time_budget": (0.0, float, "wall-clock seconds (0: none)"),
    "termination.target": (None, float, "stop at this evaluated mean return"),
    "termination.stagnation": (0, int, "stop after this many generations without improvement (0: never)"),
}


def defaults() -> dict[str, Any]:
    return {key: default for key, (default, _, _) in FIELDS.items()}


def flatten(table: dict, prefix: str = "") -> dict[str, Any]:
    """Nested TOML tables -> dotted keys."""
    flat = {}
    for key, value in table.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten(value, f"{dotted}."))
        else:
            flat[dotted] = value
    return flat


def nest(flat: dict[str, Any]) -> dict:
    """Dotted keys -> nested tables (for writing TOML); None values are left out (TOML has no null)."""
    table: dict = {}
    for key, value in flat.items():
        if value is None:
            continue
        *parents, leaf = key.split(".")
        node = table
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return table


def coerce(key: str, value: Any) -> Any:
    """`value` checked against `key`'s type; raises ValueError naming the key, the value and what is allowed."""
    if key not in FIELDS:
        raise ValueError(f"{key}: unknown setting; allowed: {', '.join(FIELDS)}")
    default, kind, _ = FIELDS[key]
    if value is None and default is None:
        return None
    ok = {
        bool: isinstance(value, bool),
        int: isinstance(value, int) and not isinstance(value, bool),
        float: isinstance(value, (int, float)) and not isinstance(value, bool),
        str: isinstance(value, str),
        list: isinstance(value, list) and all(isinstance(v, int) and not isinstance(v, bool) for v in value),
    }[kind]
    if not ok:
        allowed = "a list of integers" if kind is list else f"a {kind.__name__}"
        raise ValueError(f"{key}: {value!r} is not allowed; expected {allowed}")
    return float(value) if kind is float else value


def parse_assignment(text: str) -> tuple[str, Any]:
    """`"mutation.rate=0.2"` -> `("mutation.rate", 0.2)`; values are TOML literals, bare words are strings."""
    key, sep, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not sep or not key or not raw:
        raise ValueError(f"--set: {text!r} is malformed; expected key=value, e.g. mutation.rate=0.2")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, coerce(key, value)


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """A settings file as checked dotted keys; ValueError on a missing, malformed or unknown-key file."""
    try:
        table = tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ValueError(f"{what}: {str(path)!r} does not exist") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{what}: {str(path)!r} is not valid TOML ({err})") from None
    return {key: coerce(key, value) for key, value in flatten(table).items()}


def presets() -> dict[str, str]:
    """Preset names -> their first comment line (description)."""
    found = {}
    for path in sorted(PRESET_DIR.glob("*.toml")):
        first = path.read_text().splitlines()[0] if path.stat().st_size else ""
        found[path.stem] = first.lstrip("# ").strip()
    return found


def load_preset(name: str, env_id: str) -> dict[str, Any]:
    """A named preset; its `[env."ENV_ID"]` table, if any, overrides its top level for that env.

    An env table may start from another env's table (`inherit = "OTHER_ENV_ID"`, applied first), so envs that
    share a tuned GA (the two LunarLanders) state it once.
    """
    path = PRESET_DIR / f"{name}.toml"
    if not path.is_file():
        raise ValueError(f"--preset: unknown preset {name!r}; allowed: {', '.join(presets())}")
    table = tomllib.loads(path.read_text())
    per_env = table.pop("env", {})
    flat = flatten(table)
    flat.update(_env_table(per_env, env_id, f"{name}.toml", ()))
    return {key: coerce(key, value) for key, value in flat.items()}


def _env_table(per_env: dict, env_id: str, where: str, seen: tuple[str, ...]) -> dict[str, Any]:
    """`env_id`'s dotted settings in a preset's `env` tables, its `inherit` chain resolved (base first)."""
    own = flatten(per_env.get(env_id, {}))
    base = own.pop("inherit", None)
    if base is None:
        return own
    chain = seen + (env_id,)
    if base not in per_env or base in chain:
        why = "it inherits itself" if base in chain else "there is no such env table"
        raise ValueError(f"{where}: env.{env_id}.inherit = {base!r} is not allowed; {why}")
    return {**_env_table(per_env, base, where, chain), **own}


def resolve(env_id: str, preset: Optional[str] = None, config_file: Optional[Path] = None,
            assignments: tuple[str, ...] = (), overrides: Optional[dict[str, Any]] = None) -> dict[str, Any]:
    """The layered settings of the module docstring (the `tuned` preset for `env_id` is always the base)."""
    settings = defaults()
    settings.update(load_preset("tuned", env_id))
    if preset:
        settings.update(load_preset(preset, env_id))
    if config_file:
        settings.update(read_toml(config_file, "--config"))
    for text in assignments:
        key, value = parse_assignment(text)
        settings[key] = value
    for key, value in (overrides or {}).items():
        settings[key] = coerce(key, value)
    return settings


def build(settings: dict[str, Any], env: Env) -> tuple[GAConfig, GAParams, Termination]:
    """Validated GA objects for `env`; raises ValueError naming the first bad setting."""
    s = settings
    space = env.action_space
    policy = PolicySpec(
        obs_size=env.obs_size,
        hidden=tuple(s["policy.hidden"]),
        action_size=space.n if env.discrete else space.dim,
        discrete=env.discrete,
        action_low=0.0 if env.discrete else space.low,
        action_high=0.0 if env.discrete else space.high,
        activation=s["policy.activation"],
        obs_low=tuple(env.obs_low) if s["policy.normalize_obs"] else None,
        obs_high=tuple(env.obs_high) if s["policy.normalize_obs"] else None,
    )
    config = GAConfig(
        policy=policy,
        pop_size=s["pop"],
        generations=s["generations"],
        episodes=s["episodes"],
        elites=s["elites"],
        selection=s["selection.kind"],
        selection_size=s["selection.size"],
        tournament_size=s["selection.tournament_size"],
        crossover=s["crossover.kind"],
        crossover_points=s["crossover.points"],
        mutation=s["mutation.kind"],
        mutation_decay=s["mutation.decay"],
        immigrant_decay=s["immigrants.decay"],
        sharing=s["sharing.enabled"],
        sharing_reference=s["sharing.reference"],
        frontier=s["frontier.enabled"],
        frontier_decay=s["frontier.decay"],
        horizon_start=s["horizon.start"],
        horizon_full=s["horizon.full_at"],
        chunk=s["eval.chunk"],
        common_episodes=s["eval.common_episodes"],
        compaction=tuple(s["eval.compaction"]),
        skip_done=s["eval.skip_done"],
        refill=s["eval.refill"],
    )
    params = GAParams(
        crossover_rate=s["crossover.rate"],
        mutation_rate=s["mutation.rate"],
        mutation_sigma=s["mutation.sigma"],
        mutation_decay_rate=s["mutation.decay_rate"],
        init_scale=s["policy.init_scale"],
        immigrant_p_init=s["immigrants.p_init"],
        immigrant_decay_rate=s["immigrants.decay_rate"],
        sharing_radius=s["sharing.radius"],
        sharing_alpha=s["sharing.alpha"],
        frontier_weight=s["frontier.weight"],
        frontier_decay_rate=s["frontier.decay_rate"],
    )
    check_params(params)
    termination = Termination(
        generations=s["generations"],
        time_budget=s["termination.time_budget"],
        target=s["termination.target"],
        stagnation=s["termination.stagnation"],
        eval_episodes=s["eval.episodes"],
        candidates=s["eval.candidates"],
    )
    for key in ("termination.time_budget", "termination.stagnation"):
        if s[key] < 0:
            raise ValueError(f"{key}: {s[key]!r} is out of range; allowed: >= 0")
    if s["eval.episodes"] < 1:
        raise ValueError(f"eval.episodes: {s['eval.episodes']!r} is out of range; allowed: >= 1")
    if not 1 <= s["eval.candidates"] <= s["pop"]:
        raise ValueError(f"eval.candidates: {s['eval.candidates']!r} is out of range; allowed: 1 to pop "
                         f"({s['pop']})")
    return config, params, termination
