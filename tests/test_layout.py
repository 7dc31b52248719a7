"""The package is the library only; the paper's reproduction uses its public API."""

import ast
from pathlib import Path

import sklearn_nullspace

ROOT = Path(__file__).resolve().parents[1]


def _imports(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            yield node.module, [alias.name for alias in node.names]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, []


def test_paper_and_toolbox_comparison_import_the_public_api_only():
    files = [
        *sorted((ROOT / "paper").glob("*.py")),
        ROOT / "benchmarks" / "compare_toolbox.py",
    ]
    for path in files:
        for module, names in _imports(path):
            if not module.startswith("sklearn_nullspace"):
                continue
            private = [p for p in module.split(".") if p.startswith("_")]
            private += [n for n in names if n.startswith("_")]
            assert not private, f"{path.name} imports {module} {names}"


def test_the_library_imports_neither_the_paper_nor_the_benchmarks():
    for path in Path(sklearn_nullspace.__file__).parent.rglob("*.py"):
        for module, _ in _imports(path):
            assert not module.startswith(("paper", "benchmarks")), (path, module)


def test_every_public_name_is_exported_and_documented():
    for name in sklearn_nullspace.__all__:
        obj = getattr(sklearn_nullspace, name)
        if name != "__version__":
            assert (obj.__doc__ or "").strip(), f"{name} has no docstring"
