"""Every setting is declared once (`evojax_rl.schema`): each key reaches the object it configures, each bound is
enforced with the key in the message, the README lists exactly the declared keys, and imports run one way."""

import ast
import re
from pathlib import Path

import pytest

import envs
from evojax_rl import schema, settings
from evojax_rl.evaluation import EvalConfig
from evojax_rl.ga import GAConfig, GAParams
from evojax_rl.policy import PolicySpec
from evojax_rl.trainer import Termination

ROOT = Path(__file__).resolve().parents[1]
ENV = envs.make("CartPole-v1")
OBJECTS = (PolicySpec, GAConfig, GAParams, EvalConfig, Termination)
# Settings allowed only beside another one: the assignments that make their alternative value valid.
COMPANIONS = {"eval.tail_lanes": ("eval.skip_done=true",)}


def _alternative(entry: schema.Setting):
    """An allowed value other than the default."""
    default = entry.default
    if entry.kind is bool:
        return not default
    if entry.choices is not None:
        return next(c for c in entry.choices if c != default)
    if entry.key == "mutation.kind":
        return "random_reset+swap"
    if entry.kind is list:
        return [(entry.low or 1) + 2]
    if entry.kind is int:
        return default + 1
    if default is None:
        return 123.0
    return (default + entry.high) / 2 if entry.high is not None else default + 0.5


def _built(resolved):
    config, params, evaluation, termination = settings.build(resolved, ENV)
    return {PolicySpec: config.policy, GAConfig: config, GAParams: params, EvalConfig: evaluation,
            Termination: termination}


@pytest.mark.parametrize("key", [k for k in settings.DECLARED if k not in ("seed", "policy.normalize_obs")])
def test_every_key_reaches_the_object_it_configures(key):
    entry = settings.DECLARED[key]
    value = _alternative(entry)
    assignment = f"{key}={str(value).lower() if isinstance(value, bool) else value}"
    if isinstance(value, str):
        assignment = f'{key}="{value}"'
    resolved = settings.resolve("CartPole-v1", assignments=(assignment,) + COMPANIONS.get(key, ()))
    built = _built(resolved)
    reached = [getattr(built[cls], name) for cls in OBJECTS for name, e in schema.settings_of(cls) if e.key == key]
    expected = tuple(value) if isinstance(value, list) else value
    assert reached and all(r == expected for r in reached), (key, value, reached)


def _out_of_range(entry: schema.Setting):
    if entry.choices is not None:
        return ["nope"]
    if entry.kind is list:
        return [[entry.low - 1]] if entry.low is not None else []
    bad = []
    step = 1 if entry.kind is int else 0.5
    if entry.low is not None:
        bad.append(entry.low - step)
    if entry.high is not None:
        bad.append(entry.high + step)
    if entry.above is not None:
        bad.append(entry.above)
    return bad


CASES = [(key, bad) for key, entry in settings.DECLARED.items() for bad in _out_of_range(entry)]


@pytest.mark.parametrize("key,bad", CASES, ids=[f"{k}={b}" for k, b in CASES])
def test_every_bound_is_enforced_naming_the_key(key, bad):
    resolved = settings.resolve("CartPole-v1", overrides={key: bad})
    with pytest.raises(ValueError, match=f"^{re.escape(key)}: "):
        settings.build(resolved, ENV)


def test_declarations_are_checked_by_the_objects_too():
    """A library user who skips the config layer gets the same one-line error."""
    with pytest.raises(ValueError, match="^mutation.rate: 1.5 is not allowed"):
        schema.check(GAParams(mutation_rate=1.5))
    with pytest.raises(ValueError, match="^eval.compaction: "):
        EvalConfig(compaction=(1,))


def test_readme_lists_exactly_the_declared_settings():
    readme = (ROOT / "README.md").read_text()
    table = readme.split("<!-- settings -->\n", 1)[1].split("\n<!-- /settings -->", 1)[0]
    assert table == settings.markdown_table()


# Each package module's layer; a module may import only its own layer or lower ones.
LAYERS = [
    {"envs"},
    {"evojax_rl.schema", "evojax_rl.policy", "evojax_rl.schedules", "evojax_rl.sharding", "evojax_rl.compile_cache",
     "evojax_rl.program_store", "evojax_rl.hosts", "evojax_rl.machine"},
    {"evojax_rl.operators", "evojax_rl.fitness"},
    {"evojax_rl.ga"},
    {"evojax_rl.lanes", "evojax_rl.episode_queue", "evojax_rl.rollout", "evojax_rl.evaluation"},
    {"evojax_rl.generation", "evojax_rl.programs", "evojax_rl.batched_runs"},
    {"evojax_rl.trainer"},
    {"evojax_rl.settings", "evojax_rl.run_dir", "evojax_rl.checkpoint", "evojax_rl.deploy", "evojax_rl.plots",
     "evojax_rl.tensorboard_log", "evojax_rl.video"},
    {"evojax_rl.baselines"},
    {"evojax_rl.experiments", "evojax_rl.sweep", "evojax_rl.bench", "evojax_rl.cli", "evojax_rl.__main__"},
]


def _layer(module: str) -> int:
    for i, names in enumerate(LAYERS):
        if any(module == n or module.startswith(n + ".") for n in names):
            return i
    raise AssertionError(f"{module} is in no layer")


def test_imports_run_one_way():
    """envs <- operators / fitness / schedules <- ga <- evaluation <- generation <- trainer <- settings <- cli."""
    for path in sorted((ROOT / "evojax_rl").rglob("*.py")):
        module = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        if module == "evojax_rl":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                targets = [f"{node.module}.{a.name}" if node.module == "evojax_rl" else node.module
                           for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            for target in targets:
                if target.startswith(("evojax_rl", "envs")):
                    assert _layer(target) <= _layer(module), f"{module} imports {target}"
