"""The README's examples run as a reader would paste them, in order.

The fenced blocks of README.md are extracted and executed:

- every ```python block, in order, in one namespace (a reader's session), with a temporary
  directory as the working directory;
- every ```bash / ```sh / ```shell block, and the `$ ` lines of ```console blocks, in order, with
  `bash -e` in that same directory, so that a file one command writes is the file the next reads.

The shell session runs in a background thread from the start, beside the Python session (each is
mostly one core compiling), so that the whole README takes the time of the longer of the two.

Blocks without a language (what a command prints) and ```toml blocks are not executed; nor are the
indented (4-space) command lines, such as the fresh-machine install at the top. A failing block is
reported with its index and first line; Python tracebacks carry README.md's own line numbers.
"""

import json
import os
import re
import subprocess
import sys
import threading
import traceback
from pathlib import Path

import jax
import pytest

README = Path(__file__).resolve().parent.parent / "README.md"
SHELL_LANGUAGES = {"bash", "sh", "shell", "console"}


def fenced_blocks(text: str):
    """(language, first line number (1-based) of the code, code) for every fenced block."""
    blocks, language, start, lines = [], None, 0, []
    for number, line in enumerate(text.splitlines(), start=1):
        if language is None:
            if line.startswith("```"):
                language, start, lines = line[3:].strip().split(" ")[0].lower(), number + 1, []
        elif line.strip() == "```":
            blocks.append((language, start, "\n".join(lines) + "\n"))
            language = None
        else:
            lines.append(line)
    assert language is None, f"README.md: the block opened at line {start - 1} is never closed"
    return blocks


def shell_script(language: str, code: str) -> str:
    """The commands of a shell block: all of it, or the `$ ` lines of a console block."""
    if language == "console" and re.search(r"^\$ ", code, re.M):
        return "\n".join(line[2:] for line in code.splitlines() if line.startswith("$ ")) + "\n"
    return code


BLOCKS = fenced_blocks(README.read_text(encoding="utf-8"))
PYTHON = [(start, code) for language, start, code in BLOCKS if language == "python"]
SHELL = [
    (start, shell_script(language, code)) for language, start, code in BLOCKS if language in SHELL_LANGUAGES
]


def _label(kind: str, index: int, start: int, code: str) -> str:
    first = next((line for line in code.splitlines() if line.strip()), "")
    return f"README.md {kind} block #{index} (line {start}): {first.strip()!r}"


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """One directory for the whole README: the Python session and the shell session share it."""
    return tmp_path_factory.mktemp("readme")


def _run_shell_blocks(workdir: Path, results: list) -> None:
    """Run the shell blocks in order until one fails; append (index, start, code, run) for each."""
    env = dict(os.environ)
    env["PATH"] = os.path.dirname(sys.executable) + os.pathsep + env.get("PATH", "")
    env.update(AZACC_COMPILATION_CACHE="0", MPLBACKEND="Agg")
    env.pop("AZACC_DEBUG", None)
    for index, (start, code) in enumerate(SHELL):
        try:
            run = subprocess.run(
                ["bash", "-e", "-c", code], cwd=workdir, env=env, capture_output=True, text=True, timeout=300
            )
        except subprocess.TimeoutExpired as e:  # its output is bytes, whatever text=True says
            out, err = (b.decode(errors="replace") if b else "" for b in (e.stdout, e.stderr))
            run = subprocess.CompletedProcess(e.cmd, -9, out, err + "\n(killed: still running after 300 s)")
        results.append((index, start, code, run))
        if run.returncode != 0:
            return


@pytest.fixture(scope="module")
def shell_session(workdir):
    """The shell blocks, started at once in a thread; yields (thread, results)."""
    results: list = []
    thread = threading.Thread(target=_run_shell_blocks, args=(workdir, results), daemon=True)
    thread.start()
    yield thread, results
    thread.join()


@pytest.mark.usefixtures("shell_session")  # start the shell session first: it runs beside this one
def test_readme_python_blocks_run_in_order(workdir, monkeypatch):
    assert PYTHON, "README.md has no ```python blocks"
    monkeypatch.chdir(workdir)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("AZACC_COMPILATION_CACHE", "0")
    # A reader's fresh session: JAX's defaults (float32, standard promotion); the README's blocks
    # switch on x64 themselves. The test suite's own settings are restored afterwards.
    x64 = jax.config.jax_enable_x64
    jax.config.update("jax_enable_x64", False)
    namespace = {"__name__": "__readme__"}
    try:
        with jax.numpy_dtype_promotion("standard"):
            for index, (start, code) in enumerate(PYTHON):
                # Padding puts the code at its README line, so tracebacks point into README.md.
                compiled = compile("\n" * (start - 1) + code, str(README), "exec")
                failure = None
                try:
                    exec(compiled, namespace)
                except Exception:
                    failure = traceback.format_exc()
                if failure is not None:
                    pytest.fail(f"{_label('Python', index, start, code)} failed:\n{failure}", pytrace=False)
    finally:
        jax.config.update("jax_enable_x64", x64)


def test_readme_shell_blocks_run_in_order(shell_session):
    assert SHELL, "README.md has no ```bash blocks"
    thread, results = shell_session
    thread.join(timeout=len(SHELL) * 300)
    assert not thread.is_alive(), "the README's shell blocks did not finish"
    for index, start, code, run in results:
        if run.returncode != 0:
            pytest.fail(
                f"{_label('shell', index, start, code)} exited with status {run.returncode}\n"
                f"--- stdout\n{run.stdout[-4000:]}\n--- stderr\n{run.stderr[-4000:]}",
                pytrace=False,
            )
    assert len(results) == len(SHELL)
    # The keys the README documents for `azacc estimate --json` are the keys it prints.
    keys = {
        "azimuth": {"bias_deg", "std_deg"},
        "range": {"range_m", "range_std_m"},
        "gain": {"gain_ppm", "gain_std_ppm"},
        "time": {"time_s", "time_std_s"},
    }
    text = README.read_text(encoding="utf-8")
    assert all(f"`{key}`" in text for kind in keys.values() for key in kind)
    printed = [
        json.loads(line)
        for *_, run in results
        for line in run.stdout.splitlines()
        if line.startswith('{"biases"')
    ]
    assert printed, "no README shell block runs `azacc estimate --json`"
    for out in printed:
        assert {"biases", "kinds", "chi2_per_dof"} <= set(out)
        for radar in out["biases"].values():
            assert set().union(*(keys[kind] for kind in out["kinds"])) <= set(radar)


def test_readme_points_only_inside_the_repository():
    text = README.read_text(encoding="utf-8")
    assert "../shared" not in text
    assert "MODEL.md" not in text.replace("docs/model.md", "")
    assert "docs/model.md" in text and (README.parent / "docs" / "model.md").is_file()


def test_the_fresh_machine_commands_stay_indented_and_unexecuted():
    text = README.read_text(encoding="utf-8")
    install = "    python3 -m venv .venv && . .venv/bin/activate && pip install -e . && azacc map\n"
    tests = "    python3 -m venv .venv && . .venv/bin/activate && pip install -e '.[test]' && python -m pytest -q\n"
    assert install in text and tests in text
    assert not any("pip install" in code for _, code in SHELL)
