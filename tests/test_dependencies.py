"""The runtime dependencies in pyproject.toml are exactly the third-party packages the runtime code imports."""

import ast
import re
import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
# distribution -> module, where they differ
IMPORT_NAMES = {"tomli-w": "tomli_w", "tensorboardx": "tensorboardX", "pyyaml": "yaml"}
FIRST_PARTY = {"evojax_rl", "envs"}
# declared for a library we import, which imports them only when a feature of it is used
USED_THROUGH = {"flatbuffers": "jax.export's serialization (evojax_rl.program_store)",
                "ml_dtypes": "jax's dtypes, bounded for the start-up time"}


def _imported(package: str) -> set[str]:
    """Top-level names of every module imported anywhere under `package` (lazy imports in functions included)."""
    names = set()
    for path in (ROOT / package).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                names.add(node.module.split(".")[0])
    return names


def _modules(requirements) -> dict[str, str]:
    """Import name -> requirement string."""
    found = {}
    for requirement in requirements:
        name = re.match(r"[A-Za-z0-9_.-]+", requirement).group(0).lower()
        found[IMPORT_NAMES.get(name, name.replace("-", "_"))] = requirement
    return found


def test_runtime_dependencies_are_what_the_runtime_code_imports():
    """Optional extras (all but `test`) may be imported too: their code says how to install them when missing."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    declared = _modules(project["dependencies"])
    optional = {name for extra, requirements in project["optional-dependencies"].items() if extra != "test"
                for name in _modules(requirements)}
    imported = (_imported("evojax_rl") | _imported("envs")) - FIRST_PARTY - set(sys.stdlib_module_names) - optional
    # tomli is imported only on Python < 3.11 (tomllib before), and declared with that marker.
    assert "python_version<'3.11'" in declared.pop("tomli").replace(" ", "")
    imported.discard("tomli")
    for name in USED_THROUGH:
        declared.pop(name)
    assert set(declared) == imported, f"declared but unused: {set(declared) - imported}; " \
                                      f"imported but undeclared: {imported - set(declared)}"
