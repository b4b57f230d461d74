"""The layering the layout promises: the library never imports the study or the CLI, the study never
imports the CLI, and the kernels never import softhand (imports inside functions count too)."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def imported_modules(path: Path) -> set[str]:
    """Every module a file imports, absolute (its relative imports resolved against its package)."""
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            found.update([base] + [f"{base}.{a.name}" for a in node.names])
    return found


def modules_under(folder: str) -> dict[str, set[str]]:
    """name -> imports of every module under ``folder`` (softhand/kernels, a link to kernels/, left out)."""
    files = [p for p in (ROOT / folder).rglob("*.py") if not str(p.relative_to(ROOT)).startswith("softhand/kernels")]
    assert files, folder
    return {str(p.relative_to(ROOT)): imported_modules(p) for p in files}


def test_the_library_imports_neither_the_study_nor_the_cli():
    for name, imports in modules_under("softhand").items():
        if name.startswith(("softhand/study/", "softhand/cli.py")):
            continue
        upward = {m for m in imports if m.startswith(("softhand.study", "softhand.cli"))}
        assert not upward, f"{name} imports {sorted(upward)}"


def test_the_study_does_not_import_the_cli():
    for name, imports in modules_under("softhand/study").items():
        assert not {m for m in imports if m.startswith("softhand.cli")}, name


def test_the_kernels_import_nothing_of_softhand():
    for name, imports in modules_under("kernels").items():
        assert not {m for m in imports if m.startswith("softhand")}, name
