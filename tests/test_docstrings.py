"""Every public module, class, function and method of the library and the envs says what it is."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_public_name_has_a_docstring():
    missing = []
    for package in ("evojax_rl", "envs"):
        for path in sorted((ROOT / package).rglob("*.py")):
            tree = ast.parse(path.read_text())
            where = path.relative_to(ROOT)
            if not ast.get_docstring(tree):
                missing.append(f"{where}: module")
            for node in tree.body:
                if not isinstance(node, (ast.FunctionDef, ast.ClassDef)) or node.name.startswith("_"):
                    continue
                if not ast.get_docstring(node):
                    missing.append(f"{where}:{node.lineno} {node.name}")
                if isinstance(node, ast.ClassDef):
                    missing += [f"{where}:{m.lineno} {node.name}.{m.name}" for m in node.body
                                if isinstance(m, ast.FunctionDef) and not m.name.startswith("_")
                                and not ast.get_docstring(m)]
    assert not missing, "\n".join(missing)
