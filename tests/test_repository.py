"""The repository stands on its own: nothing in it points outside it, and the public namespace
is one list."""

import importlib
import re
from pathlib import Path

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


def test_modules_import_alone():
    for path in sorted((ROOT / "azacc").glob("_*.py")):
        importlib.import_module(f"azacc.{path.stem}")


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
