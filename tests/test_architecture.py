"""The package's shape: no module reaches into another package's private modules, and generic
code asks the model and emulator interfaces instead of probing for a kind.

(The layers themselves are checked by import-linter, `make test`'s `lint-imports`.)"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "neuroanimator"


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        yield path, ast.parse(path.read_text(), filename=str(path))


def _package_of(path: Path) -> tuple[str, ...]:
    """`("physics",)` for `neuroanimator/physics/_base.py`, `()` for top-level modules."""
    return path.relative_to(PACKAGE).parent.parts


def _imported(path: Path, node: ast.ImportFrom) -> tuple[str, ...]:
    """The absolute module path (below `neuroanimator`) an `ImportFrom` names."""
    if node.level == 0:
        parts = tuple((node.module or "").split("."))
        return parts[1:] if parts and parts[0] == "neuroanimator" else ()
    base = _package_of(path)[: len(_package_of(path)) - (node.level - 1)]
    return base + tuple((node.module or "").split(".")) if node.module else base


def test_no_module_imports_another_packages_private_modules():
    offences = []
    for path, tree in _modules():
        own = _package_of(path)
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                target = _imported(path, node)
                names = [target + (alias.name,) for alias in node.names] if node.level and not node.module else [target]
                for module in names:
                    private = [i for i, part in enumerate(module) if part.startswith("_") and part != "__init__"]
                    # `neuroanimator._io` and `_errors` are the root package's own, shared by all
                    if private and private[0] > 0 and module[: private[0]] != own[: private[0]]:
                        offences.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno} imports {'.'.join(module)}")
    assert not offences, "\n".join(offences)


def test_generic_code_never_probes_for_a_model_or_emulator_kind():
    offences = []
    for path, tree in _modules():
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ("hasattr", "getattr"):
                subject = node.args[0]
                if isinstance(subject, ast.Name) and subject.id in ("model", "emulator", "e", "m"):
                    offences.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno}: {ast.unparse(node)}")
    assert not offences, "\n".join(offences)
