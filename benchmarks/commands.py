"""What a reader waits for: every shell block of the README and the guides, with an empty
compilation cache and then with a warm one.

Each page's shell blocks run in order, `bash -e`, in a fresh directory of their own (a file one
block writes is the file the next reads), exactly as the documentation tests run them: first with
an empty persistent compilation cache (a new user's first run), then, in a second fresh
directory, with the cache the first pass filled. A block is timed as a whole; most hold one
`azacc` command (the table names the first), a few a command and the lines that prepare its
input. Targets (issue 21): ≤ 10 s cold, ≤ 3 s warm per command.

    python benchmarks/commands.py [--pages README.md docs/guides/site-a-radar.md ...]
"""

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SHELL_LANGUAGES = {"bash", "sh", "shell", "console"}
DEFAULT_PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
# The README's fresh-machine job, indented (not a fenced block) since it starts with the install.
README_JOB = (0, "azacc map\n")


def shell_blocks(path: Path) -> list[tuple[int, str]]:
    """(first line, commands) of every shell block of a page (the `$ ` lines of console blocks),
    by the documentation tests' rules."""
    blocks, language, start, lines = [], None, 0, []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if language is None:
            if line.startswith("```"):
                language, start, lines = line[3:].strip().split(" ")[0].lower(), number + 1, []
        elif line.strip() == "```":
            if language in SHELL_LANGUAGES:
                code = "\n".join(lines) + "\n"
                if language == "console" and re.search(r"^\$ ", code, re.M):
                    code = "\n".join(x[2:] for x in code.splitlines() if x.startswith("$ ")) + "\n"
                blocks.append((start, code))
            language = None
        else:
            lines.append(line)
    return blocks


def first_command(code: str) -> str:
    line = next((x.strip() for x in code.splitlines() if x.strip().startswith("azacc")), None)
    line = line or next(x.strip() for x in code.splitlines() if x.strip())
    return line if len(line) <= 60 else line[:57] + "..."


def run_page(blocks, cache: Path) -> list[tuple[float, int]]:
    """(seconds, return code) of each block, in a fresh directory, with `cache`."""
    env = dict(os.environ, MPLBACKEND="Agg", AZACC_COMPILATION_CACHE=str(cache))
    env["JAX_COMPILATION_CACHE_DIR"] = str(cache)
    env["PATH"] = os.path.dirname(sys.executable) + os.pathsep + env.get("PATH", "")
    out = []
    with tempfile.TemporaryDirectory() as cwd:
        for _, code in blocks:
            start = time.perf_counter()
            rc = subprocess.run(["bash", "-e", "-c", code], cwd=cwd, env=env, capture_output=True).returncode
            out.append((time.perf_counter() - start, rc))
            if rc != 0:
                break
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pages", nargs="+", type=Path, default=DEFAULT_PAGES)
    args = parser.parse_args()
    rows = []
    for page in args.pages:
        page = page if page.is_absolute() else ROOT / page
        blocks = ([README_JOB] if page.name == "README.md" else []) + shell_blocks(page)
        if not blocks:
            continue
        with tempfile.TemporaryDirectory() as cache:
            cold = run_page(blocks, Path(cache))
            warm = run_page(blocks, Path(cache))
        for (start, code), c, w in zip(blocks, cold, warm, strict=False):
            rows.append((f"{page.relative_to(ROOT)}:{start}", first_command(code), c, w))
    print(f"{'block':<38} {'first command':<60} {'cold s':>7} {'warm s':>7}")
    for where, command, (tc, rc_c), (tw, rc_w) in rows:
        flag = "" if rc_c == rc_w == 0 else "  (failed)"
        print(f"{where:<38} {command:<60} {tc:7.1f} {tw:7.1f}{flag}")
    cold_over = sum(1 for r in rows if r[2][0] > 10)
    warm_over = sum(1 for r in rows if r[3][0] > 3)
    print(f"\n{len(rows)} blocks: {cold_over} over 10 s cold, {warm_over} over 3 s warm")


if __name__ == "__main__":
    main()
