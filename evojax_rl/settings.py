"""Run settings: the dotted keys of config files, presets and `--set`, with their types, defaults and checks.

A run is described by a flat `{dotted key: value}` mapping (`pop`, `mutation.rate`, ...). It is resolved in
layers, each overriding the one before: the defaults below, the env's tuned preset (`presets/<ENV_ID>.toml`),
a named preset (`--preset`), a config file (`--config`), `--set key=value` pairs, and explicit CLI flags.
`build(settings, env)` turns the resolved mapping into `(GAConfig, GAParams, EvalConfig, Termination)`.

Every key is declared once, as a field of the object it configures (`evojax_rl.schema`); this module only
reads those declarations.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, Optional

from envs.core import Env
from evojax_rl import schema
from evojax_rl.evaluation import EvalConfig
from evojax_rl.ga import GAConfig, GAParams, check_params
from evojax_rl.policy import PolicySpec
from evojax_rl.schema import Setting
from evojax_rl.trainer import Termination

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

PRESET_DIR = Path(__file__).parent / "presets"


# The settings that are not a field of the objects `build` makes (the run's seed; how the policy's inputs are
# scaled, which `build` turns into the policy's `obs_low` / `obs_high`).
RUN_SETTINGS = (
    Setting("seed", 0, "PRNG seed of the run", int),
    Setting("policy.normalize_obs", True, "scale observations by the env's typical ranges", bool),
)

# Each object `build` makes, and its setting fields (`evojax_rl.schema`): one declaration per key.
_OBJECTS = (PolicySpec, GAConfig, GAParams, EvalConfig, Termination)


def _declared() -> dict[str, Setting]:
    """key -> Setting of every setting; a key declared by two objects (`generations`) must be declared alike."""
    found = {entry.key: entry for entry in RUN_SETTINGS}
    for cls in _OBJECTS:
        for _, entry in schema.settings_of(cls):
            if found.setdefault(entry.key, entry) != entry:
                raise AssertionError(f"{entry.key} is declared twice, differently")
    return found


def _grouped(declared: dict[str, Setting]) -> dict[str, Setting]:
    """The keys grouped by their first part (`mutation.*` together), groups in order of first declaration."""
    order = {}
    for key in declared:
        order.setdefault(key.split(".")[0], len(order))
    return dict(sorted(declared.items(), key=lambda item: order[item[0].split(".")[0]]))


DECLARED = _grouped(_declared())
# key: (default, type, help), for listing and parsing; list defaults as lists (TOML's arrays).
FIELDS: dict[str, tuple[Any, type, str]] = {
    key: (list(entry.default) if entry.kind is list else entry.default, entry.kind, entry.help)
    for key, entry in DECLARED.items()}


def markdown_table() -> str:
    """Every setting as a Markdown table (key, default, allowed, meaning): `evojax-rl settings` and the README."""
    rows = ["| key | default | allowed | meaning |", "|---|---|---|---|"]
    for key, entry in DECLARED.items():
        default = FIELDS[key][0]
        shown = "none" if default is None else str(default).lower() if isinstance(default, bool) else str(default)
        rows.append(f"| `{key}` | `{shown}` | {entry.allowed()} | {entry.help} |")
    return "\n".join(rows)


def defaults() -> dict[str, Any]:
    """Every setting's built-in default, by key."""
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


def load_toml(path: Path, what: str) -> dict[str, Any]:
    """A TOML file's table; ValueError naming `what` (the flag that gave it) for a missing or malformed file."""
    try:
        return tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ValueError(f"{what}: {str(path)!r} does not exist") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{what}: {str(path)!r} is not valid TOML ({err})") from None


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """A settings file as checked dotted keys; ValueError on a missing, malformed or unknown-key file."""
    return {key: coerce(key, value) for key, value in flatten(load_toml(path, what)).items()}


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
    settings.update(explicit(env_id, preset, config_file, assignments, overrides))
    return settings


def explicit(env_id: str, preset: Optional[str] = None, config_file: Optional[Path] = None,
             assignments: tuple[str, ...] = (), overrides: Optional[dict[str, Any]] = None) -> dict[str, Any]:
    """The settings the user named (the preset, the file, `--set`, the flags), layered in that order, without the
    defaults and the tuned base underneath."""
    settings = {}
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


def _fields(cls, settings: dict[str, Any]) -> dict[str, Any]:
    """The keyword arguments of `cls(...)` from resolved `settings`, by its fields' setting keys."""
    return {name: tuple(settings[entry.key]) if entry.kind is list else settings[entry.key]
            for name, entry in schema.settings_of(cls)}


def build(settings: dict[str, Any], env: Env) -> tuple[GAConfig, GAParams, EvalConfig, Termination]:
    """Validated run objects for `env`; raises ValueError naming the first bad setting."""
    s = settings
    space = env.action_space
    policy = PolicySpec(
        obs_size=env.obs_size,
        action_size=space.n if env.discrete else space.dim,
        discrete=env.discrete,
        action_low=0.0 if env.discrete else space.low,
        action_high=0.0 if env.discrete else space.high,
        obs_low=tuple(env.obs_low) if s["policy.normalize_obs"] else None,
        obs_high=tuple(env.obs_high) if s["policy.normalize_obs"] else None,
        **_fields(PolicySpec, s),
    )
    config = GAConfig(policy=policy, **_fields(GAConfig, s))
    params = GAParams(**_fields(GAParams, s))
    check_params(params)  # the other objects check their settings when they are made
    termination = Termination(**_fields(Termination, s))
    if termination.candidates > config.pop_size:
        raise ValueError(f"eval.candidates: {termination.candidates!r} is not allowed; allowed: <= pop "
                         f"({config.pop_size})")
    return config, params, EvalConfig(**_fields(EvalConfig, s)), termination
