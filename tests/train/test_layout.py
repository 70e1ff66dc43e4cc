"""The package layout's rules (docs/architecture.md), read from the source: imports run one way,
library code never reaches into benchmarks/, and no private JAX API is used."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LAYERS = ["core", "io", "envs", "algos", "nodes", "thesis", "cli"]
"""train's layers, bottom first: a module may import its own layer and those before it
(core and io are both at the bottom and may import each other's plain data)."""


def _modules(package: str):
    for path in sorted((ROOT / package).rglob("*.py")):
        yield path, ast.parse(path.read_text(), str(path))


def _imports(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.lineno, node.module
            for alias in node.names:
                yield node.lineno, f"{node.module}.{alias.name}"


def _layer(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "train" or len(parts) < 2:
        return None
    return parts[1] if parts[1] in LAYERS else None


def _rank(layer: str) -> int:
    return 0 if layer in ("core", "io") else LAYERS.index(layer)


def test_train_imports_run_one_way():
    bad = []
    for path, tree in _modules("train"):
        rel = path.relative_to(ROOT / "train")
        own = rel.parts[0].removesuffix(".py") if rel.parts else None
        if own not in LAYERS:
            continue
        for line, name in _imports(tree):
            target = _layer(name)
            if target is not None and _rank(target) > _rank(own):
                bad.append(f"train/{rel}:{line} ({own}) imports {name} ({target})")
    assert not bad, "imports against the layer order:\n" + "\n".join(sorted(set(bad)))


@pytest.mark.parametrize("package,forbidden", [("jaxbt", ("sims", "train")), ("sims", ("train",))])
def test_lower_packages_never_import_higher_ones(package, forbidden):
    bad = [f"{path.relative_to(ROOT)}:{line} imports {name}"
           for path, tree in _modules(package) for line, name in _imports(tree)
           if name.split(".")[0] in forbidden]
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("package", ["jaxbt", "sims", "train"])
def test_no_benchmarks_and_no_private_jax(package):
    bad = []
    for path, tree in _modules(package):
        for line, name in _imports(tree):
            if name.startswith(("benchmarks", "jax._src")):
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {name}")
        docstrings = {id(node.value) for node in ast.walk(tree)  # a lone string: documentation
                      if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)}
        for node in ast.walk(tree):  # a path in code (not a docstring's reference) is a use
            if (isinstance(node, ast.Constant) and isinstance(node.value, str)
                    and id(node) not in docstrings
                    and any(n in node.value for n in ("BENCHMARKS.md", "benchmarks/"))):
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno} uses {node.value!r}")
    assert not bad, "\n".join(bad)
