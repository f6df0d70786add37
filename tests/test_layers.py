"""The architecture: each layer imports only the layers below it (docs/architecture.md).

Every import counts, at module level, inside functions and under ``TYPE_CHECKING`` alike: a
lower layer that needs an upper one's type must be passed the object, not import its class.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import mobman_pin

pytestmark = pytest.mark.quick  # the quick tier: pytest -m quick

PACKAGE = Path(mobman_pin.__file__).resolve().parent
#: Each layer, and the layers it must never import.
FORBIDDEN = {
    "model": ("control", "sim", "studies", "viz", "cli"),
    "control": ("sim", "studies", "viz", "cli"),
    "sim": ("studies", "viz", "cli"),
    "viz": ("studies", "cli"),
    "studies": ("cli",),
}
SHARED = ("errors", "validation", "settings", "files", "forked", "progress", "ops", "version")


def _imports(path: Path) -> list[tuple[int, str]]:
    """``(line, absolute module)`` of every import in a module of the package."""
    pkg = ["mobman_pin", *path.relative_to(PACKAGE).with_suffix("").parts[:-1]]
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[: len(pkg) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
                names = [] if node.module else [a.name for a in node.names]
                out += [(node.lineno, f"{mod}.{n}") for n in names] or [(node.lineno, mod)]
            else:
                out.append((node.lineno, node.module or ""))
        elif isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
    return out


def _layer_of(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "mobman_pin" else None


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_layer_imports_only_downward(layer):
    bad = []
    for f in sorted((PACKAGE / layer).rglob("*.py")):
        for line, module in _imports(f):
            if module == "mobman_pin" or _layer_of(module) in FORBIDDEN[layer]:
                bad.append(f"{f.relative_to(PACKAGE)}:{line} imports {module}")
    assert not bad, f"the {layer} layer imports an upper layer:\n" + "\n".join(bad)


def test_shared_modules_import_no_layer():
    layers = set(FORBIDDEN) | {"cli"}
    for name in SHARED:
        for line, module in _imports(PACKAGE / f"{name}.py"):
            assert _layer_of(module) not in layers, f"{name}.py:{line} imports {module}"


def test_every_module_is_in_a_layer():
    top = {p.stem for p in PACKAGE.glob("*.py")} - {"__init__"}
    assert top == {*SHARED, "cli"}, f"modules outside the layers: {sorted(top - {*SHARED, 'cli'})}"
    assert {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists()} == set(
        FORBIDDEN
    )


def test_no_private_name_crosses_modules():
    """``from x import _name`` and ``obj._attr`` of another module's object are not used in the package."""
    bad = []
    for f in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(f.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.ImportFrom)
                and node.module
                and "mobman_pin" in (node.module + "mobman_pin")
            ):
                bad += [
                    f"{f.name}:{node.lineno} imports {a.name}"
                    for a in node.names
                    if a.name.startswith("_") and not a.name.startswith("__")
                ]
            if (
                isinstance(node, ast.Attribute)
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
                and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))
            ):
                bad.append(f"{f.relative_to(PACKAGE)}:{node.lineno} uses .{node.attr}")
    allowed = {"_replace", "_asdict", "_fields", "_exit", "_actions", "_choices_actions", "_get_help_string"}
    allowed.add("_address")  # MuJoCo's own: the mjModel's and mjData's pointer, for the C step
    bad = [b for b in bad if b.rsplit(".", 1)[-1] not in allowed]
    assert not bad, "private names used across modules:\n" + "\n".join(bad)


def test_all_lists_exactly_the_public_api():
    public = {n for n in vars(mobman_pin) if not n.startswith("_")}
    modules = {n for n in public if type(getattr(mobman_pin, n)).__name__ == "module"}
    assert set(mobman_pin.__all__) == public - modules
    for name in mobman_pin.__all__:
        assert getattr(mobman_pin, name) is not None


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE).with_suffix("").parts
    return ".".join(["mobman_pin", *(parts[:-1] if parts[-1] == "__init__" else parts)])


def test_no_import_cycle():
    """No module reaches itself through the package's imports — those inside functions and under
    ``TYPE_CHECKING`` included (an import inside a function hides a cycle, it does not remove it).
    A package's ``__init__`` re-exports its modules and is left out, as importing a submodule runs it."""
    files = {_module_name(f): f for f in PACKAGE.rglob("*.py")}
    modules = {m for m, f in files.items() if f.name != "__init__.py"}
    edges: dict[str, set[str]] = {m: set() for m in modules}
    for m in modules:
        for _, target in _imports(files[m]):
            for t in (target, target.rsplit(".", 1)[0]):
                if t in modules and t != m:
                    edges[m].add(t)
                    break

    def reach(a: str) -> set[str]:
        seen, todo = set(), [a]
        while todo:
            for b in edges[todo.pop()]:
                if b not in seen:
                    seen.add(b)
                    todo.append(b)
        return seen

    cycles = sorted({tuple(sorted(b for b in reach(m) if m in reach(b))) for m in modules if m in reach(m)})
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)
