"""The repository stands on its own: nothing in it points outside it, and the public namespace
is one list."""

import importlib
import re
from pathlib import Path

import pytest

import azacc

ROOT = Path(__file__).resolve().parent.parent


def _text_files():
    for pattern in ("azacc/**/*.py", "tests/*.py", "notebooks/*.py", "benchmarks/*.py", "docs/*.md", "*.md"):
        yield from ROOT.glob(pattern)


def test_nothing_points_outside_the_repository():
    outside = re.compile(r"\.\./shared|(?<!docs/)(?<!model\.)\bMODEL\.md\b")
    hits = [
        f"{p.relative_to(ROOT)}:{i}"
        for p in _text_files()
        if p.name not in ("test_repository.py", "test_readme.py")
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if outside.search(line)
    ]
    assert not hits, hits


def test_public_names_resolve_and_agree_with_the_type_checking_block():
    for name in azacc.__all__:
        assert getattr(azacc, name) is not None
    source = (ROOT / "azacc" / "__init__.py").read_text()
    typed = set(re.findall(r"import (\w+) as \1", source))
    assert typed == set(azacc.__all__)


def test_no_private_names_cross_modules():
    offenders = []
    for path in (ROOT / "azacc").rglob("*.py"):
        for module, names in re.findall(
            r"from \.+[\w.]* import \(([^)]*)\)|from \.+[\w.]* import ([^\n(]+)", path.read_text()
        ):
            for name in (module or names).replace("\n", " ").split(","):
                name = name.strip().split(" as ")[0]
                if name.startswith("_") and name != "__version__":
                    offenders.append(f"{path.relative_to(ROOT)}: {name}")
    assert not offenders, offenders


def private_modules() -> dict[str, Path]:
    """azacc's private modules, top level and in the layer subpackages: dotted name -> path."""
    package = ROOT / "azacc"
    paths = [*package.glob("_*.py"), *package.glob("_*/*.py")]
    return {
        ".".join(("azacc", *p.relative_to(package).with_suffix("").parts)).removesuffix(".__init__"): p
        for p in sorted(paths)
        if p.name != "__init__.py" or p.parent != package
    }


def test_modules_import_alone():
    for name in private_modules():
        importlib.import_module(name)


# What each layer may import (besides itself); every other layer may import anything.
FOUNDATION = "foundation"
LAYERS = {
    FOUNDATION: set(),
    "_engine": {FOUNDATION},
    "_maps": {FOUNDATION, "_engine"},
    "_estimation": {FOUNDATION, "_engine"},
    "_scenario": {FOUNDATION, "_engine"},
    "io": {FOUNDATION, "_engine", "_estimation"},
    "_design": {FOUNDATION, "_engine", "_maps", "_estimation", "io"},
}
# The one import against the grain, lazy: a GridMap writes itself through io.xarray.
AGAINST_THE_GRAIN = {("azacc._maps.grid", "azacc.io.xarray")}


def layer_of(module: str) -> str:
    part = module.split(".")[1] if module.count(".") else ""
    if part in LAYERS:
        return part
    return FOUNDATION if part.startswith("_") and part != "__init__" else "edge"


def test_each_layer_imports_only_the_layers_beneath_it():
    """The layers of docs/api/index.md: the model never imports maps, estimation or design;
    maps and estimation never import each other or design; lazy imports included."""
    import ast

    offenders = []
    for path in (ROOT / "azacc").rglob("*.py"):
        name = ".".join(("azacc", *path.relative_to(ROOT / "azacc").with_suffix("").parts)).removesuffix(
            ".__init__"
        )
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        mine = layer_of(name)
        if mine == "edge":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.level and node.module:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                target = f"{base}.{node.module}"
                theirs = layer_of(target)
                if theirs != mine and theirs not in LAYERS[mine] and (name, target) not in AGAINST_THE_GRAIN:
                    offenders.append(f"{name} ({mine}) imports {target} ({theirs})")
    assert not offenders, offenders


def test_the_api_layout_page_lists_every_module_of_the_package():
    """docs/api/index.md's package layout is tested against the code: every module and
    subpackage of azacc/ is named there, and nothing that does not exist."""
    root = Path(__file__).resolve().parents[1]
    page = (root / "docs" / "api" / "index.md").read_text(encoding="utf-8")
    layout = page.split("## Package layout", 1)[1]
    listed = set(re.findall(r"^      (\S+\.py|\S+/)", layout, flags=re.M))
    package = root / "azacc"
    present = {p.name for p in package.glob("*.py")} | {
        p.name + "/" for p in package.iterdir() if p.is_dir() and (p / "__init__.py").exists()
    }
    assert present - listed == set(), f"modules missing from the layout page: {sorted(present - listed)}"
    assert listed - present == set(), f"the layout page names what does not exist: {sorted(listed - present)}"
    # Each layer subpackage's modules, listed beneath it one level deeper.
    for block in re.findall(
        r"^      (_\w+)/.*\n((?:        .*\n|                       .*\n)*)", layout, flags=re.M
    ):
        name, body = block
        listed = set(re.findall(r"^        (\S+\.py)", body, flags=re.M))
        present = {p.name for p in (package / name).glob("*.py")} - {"__init__.py"}
        assert listed == present, (
            f"{name}/: listed {sorted(listed - present)}, missing {sorted(present - listed)}"
        )


def test_no_import_circles_in_the_package():
    """No module imports, at any level (lazy imports in functions included), a module that
    imports it back, directly or through others: the layers run one way."""
    import ast

    root = Path(__file__).resolve().parents[1] / "azacc"
    modules = {}
    for path in root.rglob("*.py"):
        name = ".".join(("azacc", *path.relative_to(root).with_suffix("").parts)).removesuffix(".__init__")
        modules[name] = path
    edges = {name: set() for name in modules}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                target = f"{base}.{node.module}" if node.module else base
                for candidate in (target, *(f"{target}.{a.name}" for a in node.names)):
                    if candidate in modules and candidate not in (name, "azacc"):
                        edges[name].add(candidate)

    def reaches(start, goal, seen):
        for nxt in edges[start] - seen:
            if nxt == goal or reaches(nxt, goal, seen | {nxt}):
                return True
        return False

    circles = sorted(f"{a} <-> {b}" for a in edges for b in edges[a] if a < b and reaches(b, a, {b}))
    assert circles == [], circles


def test_every_seeded_defect_still_finds_its_source_text():
    """tools/mutation_check.py seeds each defect by replacing an exact piece of source: a move or
    a rewrite of that piece would silently leave the defect unseeded (the coverage edge's did,
    when visibility moved to `_engine/coverage.py`). Skipped while the check itself runs: the
    seeded file then holds the defect, not the text."""
    import importlib.util
    import os

    if os.environ.get("AZACC_MUTATION_CHECK"):
        pytest.skip("tools/mutation_check.py is running: the source holds a seeded defect")

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("mutation_check", root / "tools" / "mutation_check.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    for name, (path, source, _, _) in module.MUTATIONS.items():
        assert (root / path).read_text(encoding="utf-8").count(source) == 1, f"mutation {name}: {path}"
