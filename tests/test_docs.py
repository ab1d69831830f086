"""The examples of the README and of the documentation site run, as a reader would paste them.

The pages are README.md and every docs/**/*.md. The fenced blocks of each page are extracted and
executed, each page in a session and a temporary directory of its own:

- every ```python block of the page, in order, in one namespace (a reader's session), with the
  page's directory as the working directory;
- every ```bash / ```sh / ```shell block, and the `$ ` lines of ```console blocks, in order, with
  `bash -e` in that same directory, so that a file one command writes is the file the next reads.

The shell sessions of all pages run one after another in a background thread from the start,
beside the Python sessions (each is mostly one core compiling), so that the whole takes about the
time of the longer of the two. A page's Python and shell sessions share its directory but run at
the same time: a shell block must not read what a Python block writes.

Blocks without a language (what a command prints) are not executed, and ```toml blocks are only
parsed; nor are the indented (4-space) command lines, such as the fresh-machine install at the top
of the README. A failing block is reported with its page, index and first line; Python tracebacks
carry the page's own line numbers.

The API reference is checked too: every public name of azacc has its `::: azacc.NAME` entry.
"""

import json
import os
import re
import subprocess
import sys
import threading
import tomllib
import traceback
from pathlib import Path

import jax
import pytest

import azacc

# Notebooks and documentation pages: the slow tier (docs/developing.md).
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = ROOT / "docs"
PAGES = [README, *sorted(DOCS.rglob("*.md"))]
SHELL_LANGUAGES = {"bash", "sh", "shell", "console"}
SHELL_TIMEOUT = 300  # s, one block


def fenced_blocks(path: Path):
    """(language, first line number (1-based) of the code, code) for every fenced block."""
    blocks, language, start, lines = [], None, 0, []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if language is None:
            if line.startswith("```"):
                language, start, lines = line[3:].strip().split(" ")[0].lower(), number + 1, []
        elif line.strip() == "```":
            blocks.append((language, start, "\n".join(lines) + "\n"))
            language = None
        else:
            lines.append(line)
    assert language is None, f"{_name(path)}: the block opened at line {start - 1} is never closed"
    return blocks


def shell_script(language: str, code: str) -> str:
    """The commands of a shell block: all of it, or the `$ ` lines of a console block."""
    if language == "console" and re.search(r"^\$ ", code, re.M):
        return "\n".join(line[2:] for line in code.splitlines() if line.startswith("$ ")) + "\n"
    return code


def _name(path: Path) -> str:
    return str(path.relative_to(ROOT))


BLOCKS = {path: fenced_blocks(path) for path in PAGES}
PYTHON = {
    path: [(start, code) for language, start, code in blocks if language == "python"]
    for path, blocks in BLOCKS.items()
}
SHELL = {
    path: [
        (start, shell_script(language, code))
        for language, start, code in blocks
        if language in SHELL_LANGUAGES
    ]
    for path, blocks in BLOCKS.items()
}
PYTHON_PAGES = [path for path in PAGES if PYTHON[path]]
SHELL_PAGES = [path for path in PAGES if SHELL[path]]


def _label(path: Path, kind: str, index: int, start: int, code: str) -> str:
    first = next((line for line in code.splitlines() if line.strip()), "")
    return f"{_name(path)} {kind} block #{index} (line {start}): {first.strip()!r}"


class ShellSessions:
    """Every page's shell blocks, page after page, in a background thread started at once."""

    def __init__(self, workdirs: dict):
        self.workdirs = workdirs
        self.results = {path: [] for path in SHELL_PAGES}  # (index, start, code, run)
        self.done = {path: threading.Event() for path in SHELL_PAGES}
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        env = dict(os.environ)
        env["PATH"] = os.path.dirname(sys.executable) + os.pathsep + env.get("PATH", "")
        env.update(MPLBACKEND="Agg")  # the suite's compilation cache (conftest.py) is inherited
        env.pop("AZACC_DEBUG", None)
        for path in SHELL_PAGES:
            try:
                for index, (start, code) in enumerate(SHELL[path]):
                    run = _run_shell(code, self.workdirs[path], env)
                    self.results[path].append((index, start, code, run))
                    if run.returncode != 0:
                        break
            finally:
                self.done[path].set()


def _run_shell(code: str, cwd: Path, env: dict) -> subprocess.CompletedProcess:
    try:
        return subprocess.run(
            ["bash", "-e", "-c", code],
            cwd=cwd,
            env=env,
            capture_output=True,
            text=True,
            timeout=SHELL_TIMEOUT,
        )
    except subprocess.TimeoutExpired as e:  # its output is bytes, whatever text=True says
        out, err = (b.decode(errors="replace") if b else "" for b in (e.stdout, e.stderr))
        return subprocess.CompletedProcess(
            e.cmd, -9, out, err + f"\n(killed: still running after {SHELL_TIMEOUT} s)"
        )


@pytest.fixture(scope="module")
def workdirs(tmp_path_factory):
    """One directory per page: the page's Python session and its shell session share it."""
    return {path: tmp_path_factory.mktemp(path.stem.replace(".", "_")) for path in PAGES}


@pytest.fixture(scope="module", autouse=True)
def shell_sessions(workdirs):
    """Started before the first test of this module, so that it runs beside the Python sessions."""
    sessions = ShellSessions(workdirs)
    yield sessions
    sessions.thread.join()


@pytest.mark.parametrize("page", PYTHON_PAGES, ids=_name)
def test_python_blocks_run_in_order(page, workdirs, monkeypatch):
    monkeypatch.chdir(workdirs[page])
    monkeypatch.setenv("MPLBACKEND", "Agg")
    # A reader's fresh session: JAX's defaults (float32, standard promotion); the pages' blocks
    # switch on x64 themselves. The test suite's own settings are restored afterwards.
    x64 = jax.config.jax_enable_x64
    jax.config.update("jax_enable_x64", False)
    namespace = {"__name__": "__docs__"}
    try:
        with jax.numpy_dtype_promotion("standard"):
            for index, (start, code) in enumerate(PYTHON[page]):
                # Padding puts the code at its page's line, so tracebacks point into the page.
                compiled = compile("\n" * (start - 1) + code, str(page), "exec")
                failure = None
                try:
                    exec(compiled, namespace)
                except Exception:
                    failure = traceback.format_exc()
                if failure is not None:
                    pytest.fail(
                        f"{_label(page, 'Python', index, start, code)} failed:\n{failure}", pytrace=False
                    )
    finally:
        jax.config.update("jax_enable_x64", x64)
        import matplotlib.pyplot as plt

        plt.close("all")


@pytest.mark.parametrize("page", SHELL_PAGES, ids=_name)
def test_shell_blocks_run_in_order(page, shell_sessions):
    finished = shell_sessions.done[page].wait(timeout=sum(len(SHELL[p]) for p in SHELL_PAGES) * SHELL_TIMEOUT)
    assert finished, f"{_name(page)}: the shell blocks did not finish"
    results = shell_sessions.results[page]
    for index, start, code, run in results:
        if run.returncode != 0:
            pytest.fail(
                f"{_label(page, 'shell', index, start, code)} exited with status {run.returncode}\n"
                f"--- stdout\n{run.stdout[-4000:]}\n--- stderr\n{run.stderr[-4000:]}",
                pytrace=False,
            )
    assert len(results) == len(SHELL[page])


def test_estimate_json_prints_the_documented_keys(shell_sessions):
    # The keys the estimation guide documents for `azacc estimate --json` are the keys it prints.
    page = DOCS / "guides" / "estimate-biases.md"
    keys = {
        "azimuth": {"azimuth_deg", "azimuth_std_deg"},
        "range": {"range_m", "range_std_m"},
        "gain": {"gain_ppm", "gain_std_ppm"},
        "time": {"time_s", "time_std_s"},
    }
    text = page.read_text(encoding="utf-8")
    assert all(f"`{key}`" in text for kind in keys.values() for key in kind)
    assert shell_sessions.done[page].wait(timeout=len(SHELL[page]) * SHELL_TIMEOUT * 4)
    printed = [
        json.loads(line)
        for *_, run in shell_sessions.results[page]
        for line in run.stdout.splitlines()
        if line.startswith('{"biases"')
    ]
    assert printed, f"no shell block of {_name(page)} runs `azacc estimate --json`"
    for out in printed:
        assert {"biases", "kinds", "chi2_per_dof"} <= set(out)
        for radar in out["biases"].values():
            assert set().union(*(keys[kind] for kind in out["kinds"])) <= set(radar)


def test_toml_blocks_parse():
    blocks = [
        (path, start, code) for path in PAGES for language, start, code in BLOCKS[path] if language == "toml"
    ]
    assert blocks
    for path, start, code in blocks:
        try:
            tomllib.loads(code)
        except tomllib.TOMLDecodeError as e:
            pytest.fail(f"{_name(path)} toml block (line {start}): {e}", pytrace=False)


def test_every_public_name_is_in_the_api_reference():
    entries = {
        name
        for page in (DOCS / "api").glob("*.md")
        for name in re.findall(r"^::: azacc\.([\w.]+)\s*$", page.read_text(encoding="utf-8"), re.M)
    }
    missing = sorted(set(azacc.__all__) - entries)
    assert not missing, f"public names without a `::: azacc.NAME` entry in docs/api/: {missing}"
    for module in ("io.xarray", "io.asterix", "interop.stonesoup", "plotting"):
        assert module in entries, f"docs/api/ has no `::: azacc.{module}`"
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    assert all(f"api/{page.name}" in nav for page in (DOCS / "api").glob("*.md"))


def test_pages_point_only_inside_the_repository():
    # Spelled in pieces: tests/test_repository.py looks for these strings in every file.
    outside = ("../" + "shared", "MODEL" + ".md")
    for path in PAGES:
        text = path.read_text(encoding="utf-8").replace("docs/model.md", "")
        assert not any(s in text for s in outside), _name(path)
    # The README's links into the site are relative links to docs/*.md, so that they work on
    # GitHub too; every one of them names a page that exists.
    readme = README.read_text(encoding="utf-8")
    links = re.findall(r"\]\((docs/[^)#\s]+)", readme)
    assert "docs/model.md" in links and "docs/index.md" in links
    assert all((ROOT / link).is_file() for link in links), links


def test_the_fresh_machine_commands_stay_indented_and_unexecuted():
    text = README.read_text(encoding="utf-8")
    install = "    python3 -m venv .venv && . .venv/bin/activate && pip install -e . && azacc map\n"
    tests = "    python3 -m venv .venv && . .venv/bin/activate && pip install -e '.[test]' && python -m pytest -q\n"
    assert install in text and tests in text
    assert text.index(install) < text.index(tests) < text.index("```")  # the README's first commands
    assert not any("pip install" in code for path in SHELL_PAGES for _, code in SHELL[path])
    # The README's test command is the one CI runs.
    assert "python -m pytest -q\n" in (ROOT / ".ci" / "run").read_text(encoding="utf-8")
