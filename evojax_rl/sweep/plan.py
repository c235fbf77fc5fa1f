"""What a sweep runs, checked before anything runs: its settings (a grid, a random sample, or both) x seeds.

A sweep is base settings (the usual layers of `evojax_rl.settings.resolve`: the env's tuned preset, `--preset`,
`--config`, `--set`) with some keys swept:

- grid keys take each of their listed values, every combination (the Cartesian product, first key outermost);
- sample keys are drawn `samples` times (`log:LOW:HIGH` log-uniform, `uniform:LOW:HIGH`, `choice:A,B,...`), one
  draw setting every sample key at once; each draw is combined with every grid point (draws innermost);
- every setting runs with `seeds` seeds: `base["seed"] + i` for `i < seeds`.

The draws come from NumPy's generator seeded with `base["seed"]`, so the same command plans the same sweep.
Every error is a ValueError of one line naming the field, the value and what is allowed (the CLI's exit 2).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from evojax_rl import schema, settings
from evojax_rl.evaluation import EvalConfig
from evojax_rl.ga import GAConfig, GAParams
from evojax_rl.policy import PolicySpec

# The keys a sweep may vary: the fields of the objects the run's program is built from, and how observations are
# scaled. The seed is `--seeds`'; the stopping rules and the champion's evaluation (`termination.*`,
# `eval.episodes`, `eval.candidates`) are not part of a sweep's whole runs, which always run `generations`.
SWEEPABLE = tuple(key for key in settings.FIELDS
                  if key == "policy.normalize_obs"
                  or any(entry.key == key for cls in (PolicySpec, GAConfig, GAParams, EvalConfig)
                         for _, entry in schema.settings_of(cls)))
SAMPLE_FORMS = "KEY=log:LOW:HIGH, KEY=uniform:LOW:HIGH or KEY=choice:A,B,..."
FILE_KEYS = ("grid", "sample", "seeds", "samples")


@dataclasses.dataclass(frozen=True)
class Draw:
    """How one sample key is drawn.

    Attributes:
      kind: `log` (log-uniform in [low, high]), `uniform` (uniform in [low, high]) or `choice` (one of `values`,
        equally likely).
      values: `(low, high)` for `log` / `uniform`, the choices for `choice`.
    """

    kind: str
    values: tuple

    def draw(self, rng: np.random.Generator, count: int, integer: bool) -> list:
        """`count` values; an `integer` key's numbers are rounded to the nearest integer (still in [low, high])."""
        if self.kind == "choice":
            return [self.values[i] for i in rng.integers(len(self.values), size=count)]
        low, high = self.values
        if self.kind == "log":
            numbers = np.exp(rng.uniform(math.log(low), math.log(high), count))
        else:
            numbers = rng.uniform(low, high, count)
        return [int(x) for x in np.rint(numbers)] if integer else [float(x) for x in numbers]

    def to_json(self) -> dict:
        """The draw as JSON-able values (stored in `sweep.json`)."""
        return {"kind": self.kind, "values": list(self.values)}


@dataclasses.dataclass(frozen=True)
class Plan:
    """A checked sweep.

    Attributes:
      env_id: the env.
      base: the resolved settings every run starts from (every key of `settings.FIELDS`).
      grid: key -> its values, in order.
      sample: key -> its `Draw`.
      samples: draws of the sample keys (0 without sample keys).
      seeds: seeds per setting.
      points: the swept values of each setting (key -> value), in the order of the module docstring.
    """

    env_id: str
    base: dict[str, Any]
    grid: dict[str, list]
    sample: dict[str, Draw]
    samples: int
    seeds: int
    points: list[dict[str, Any]]

    @property
    def keys(self) -> list[str]:
        """The swept keys: grid keys, then sample keys."""
        return [*self.grid, *self.sample]

    @property
    def seed_values(self) -> list[int]:
        """The seeds every setting runs with."""
        return [self.base["seed"] + i for i in range(self.seeds)]

    def settings(self, point: int) -> dict[str, Any]:
        """The resolved settings of setting `point`."""
        return {**self.base, **self.points[point]}

    def to_json(self) -> dict:
        """The plan as JSON-able values (stored in `sweep.json`, compared on `--resume`)."""
        return {"env_id": self.env_id, "grid": self.grid, "sample": {k: d.to_json() for k, d in self.sample.items()},
                "samples": self.samples, "seeds": self.seeds, "base": self.base, "points": self.points}


def _split(raw: str) -> list[str]:
    """`"0.1,[4,4],x"` -> `["0.1", "[4,4]", "x"]`: split at the commas outside brackets (list values keep theirs)."""
    items, depth, start = [], 0, 0
    for i, char in enumerate(raw):
        depth += {"[": 1, "]": -1}.get(char, 0)
        if char == "," and depth == 0:
            items.append(raw[start:i])
            start = i + 1
    return [item.strip() for item in [*items, raw[start:]]]


def _literal(key: str, text: str) -> Any:
    """One value of `key` written as on `--set` (a TOML literal, bare words strings), type-checked."""
    return settings.parse_assignment(f"{key}={text}")[1]


def _check_key(key: str, where: str) -> None:
    """ValueError unless `key` is a setting a sweep may vary (naming those, not every setting, as allowed)."""
    if key not in settings.FIELDS:
        raise ValueError(f"{key}: unknown setting; allowed: {', '.join(SWEEPABLE)}")
    if key not in SWEEPABLE:
        raise ValueError(f"{where}: {key!r} cannot be swept (a sweep's runs all run `generations` generations and "
                         f"score no champion; the seed is --seeds'); allowed: {', '.join(SWEEPABLE)}")


def grid_values(key: str, values: Sequence[Any], where: str = "--grid") -> list:
    """`values` of grid key `key`, each type- and range-checked; ValueError on an unknown or unsweepable key, no
    values, a repeated value, or a value `key` does not allow."""
    _check_key(key, where)
    if not values:
        raise ValueError(f"{where}: {key} has no values; allowed: one or more, e.g. {key}=V1,V2")
    checked = []
    for value in values:
        value = settings.coerce(key, value)
        settings.DECLARED[key].check_value(value)
        if value in checked:
            raise ValueError(f"{where}: {key} lists {value!r} twice; allowed: each value once")
        checked.append(value)
    return checked


def parse_grid(text: str) -> tuple[str, list]:
    """`"mutation.rate=0.05,0.1"` -> `("mutation.rate", [0.05, 0.1])` (values as on `--set`; a list value keeps
    its brackets: `policy.hidden=[4],[8,8]`)."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ValueError(f"--grid: {text!r} is malformed; allowed: KEY=V1,V2,..., e.g. mutation.rate=0.05,0.1")
    _check_key(key, "--grid")
    items = _split(raw) if raw.strip() else []
    if "" in items:
        raise ValueError(f"--grid: {text!r} has an empty value; allowed: KEY=V1,V2,..., e.g. mutation.rate=0.05,0.1")
    return key, grid_values(key, [_literal(key, item) for item in items])


def parse_sample(text: str) -> tuple[str, Draw]:
    """`"mutation.sigma=log:0.01:1"` -> `("mutation.sigma", Draw("log", (0.01, 1.0)))`, its bounds or choices
    checked against the key."""
    key, sep, spec = (part.strip() for part in text.partition("="))
    kind, _, rest = spec.partition(":")
    if not sep or not key or kind not in ("log", "uniform", "choice") or not rest.strip():
        raise ValueError(f"--sample: {text!r} is malformed; allowed: {SAMPLE_FORMS}")
    _check_key(key, "--sample")
    if kind == "choice":
        items = _split(rest)
        if "" in items:
            raise ValueError(f"--sample: {text!r} has an empty choice; allowed: KEY=choice:A,B,...")
        return key, Draw(kind, tuple(grid_values(key, [_literal(key, item) for item in items], "--sample")))
    bounds = rest.split(":")
    if settings.FIELDS[key][1] not in (int, float):
        raise ValueError(f"{key}: {spec!r} is not allowed; allowed: choice:A,B,... ({key} is not a number)")
    if len(bounds) != 2:
        raise ValueError(f"--sample: {text!r} is malformed; allowed: {SAMPLE_FORMS}")
    low, high = (_literal(key, bound) for bound in bounds)
    for bound in (low, high):
        settings.DECLARED[key].check_value(bound)
    if not low < high or (kind == "log" and low <= 0):
        rule = "0 < LOW < HIGH" if kind == "log" else "LOW < HIGH"
        raise ValueError(f"{key}: {spec!r} is not allowed; allowed: {kind}:LOW:HIGH with {rule}")
    return key, Draw(kind, (low, high))


def read_file(path: Path) -> dict[str, Any]:
    """A sweep file: `[grid]` (key = [values]), `[sample]` (key = "log:LOW:HIGH" ...), `seeds`, `samples`; keys
    dotted or as tables. Returns `{"grid": {key: values}, "sample": {key: Draw}, "seeds": n?, "samples": n?}`."""
    table = settings.load_toml(path, "--file")
    for name in table:
        if name not in FILE_KEYS:
            raise ValueError(f"--file: {name!r} is not allowed; allowed: {', '.join(FILE_KEYS)}")
    grid, sample = {}, {}
    for key, values in settings.flatten(table.get("grid", {})).items():
        if not isinstance(values, list):
            raise ValueError(f"--file: grid.{key} = {values!r} is not allowed; allowed: a list of values")
        grid[key] = grid_values(key, values, "--file")
    for key, spec in settings.flatten(table.get("sample", {})).items():
        if not isinstance(spec, str):
            raise ValueError(f"--file: sample.{key} = {spec!r} is not allowed; allowed: a string, {SAMPLE_FORMS}")
        sample[key] = parse_sample(f"{key}={spec}")[1]
    counts = {}
    for name in ("seeds", "samples"):
        if name in table:
            if not isinstance(table[name], int) or isinstance(table[name], bool):
                raise ValueError(f"--file: {name} = {table[name]!r} is not allowed; allowed: an integer >= 1")
            counts[name] = table[name]
    return {"grid": grid, "sample": sample, **counts}


def make_plan(env_id: str, base: dict[str, Any], grid: dict[str, list], sample: dict[str, Draw],
              samples: Optional[int], seeds: int) -> Plan:
    """The checked `Plan` (the grid points and draws of the module docstring); ValueError on nothing to sweep, a
    key both gridded and sampled, or bad counts. Each setting's own checks are `build`'s."""
    if not grid and not sample:
        raise ValueError("--grid: nothing to sweep; allowed: --grid KEY=V1,V2,..., --sample "
                         f"{SAMPLE_FORMS} (with --samples N), or a --file with [grid] / [sample]")
    for key in grid:
        if key in sample:
            raise ValueError(f"--sample: {key} is also a grid key; allowed: each key gridded or sampled, once")
    if seeds < 1:
        raise ValueError(f"--seeds: {seeds} is out of range; allowed: >= 1")
    if sample and samples is None:
        raise ValueError("--samples: missing; allowed: the number of draws of the --sample keys, >= 1")
    if not sample and samples is not None:
        raise ValueError(f"--samples: {samples} is given without --sample; allowed: only with --sample KEY=SPEC")
    if samples is not None and samples < 1:
        raise ValueError(f"--samples: {samples} is out of range; allowed: >= 1")
    rng = np.random.default_rng(base["seed"])
    drawn = {key: d.draw(rng, samples, settings.FIELDS[key][1] is int) for key, d in sample.items()}
    draws = [{key: values[i] for key, values in drawn.items()} for i in range(samples or 1)]
    points = [{**dict(zip(grid, combo)), **draw} for combo in itertools.product(*grid.values()) for draw in draws]
    return Plan(env_id, dict(base), dict(grid), dict(sample), samples or 0, seeds, points)


def from_json(data: dict) -> Plan:
    """The `Plan` of `Plan.to_json()` (a sweep folder's sweep.json)."""
    sample = {key: Draw(d["kind"], tuple(d["values"])) for key, d in data["sample"].items()}
    return Plan(data["env_id"], data["base"], data["grid"], sample, data["samples"], data["seeds"], data["points"])
