"""The documentation site's own code (mkdocs.yml names this file under `hooks:`).

- **Gallery.** The site renders the notebooks as executed by the tests: tests/test_notebooks.py
  writes each executed notebook to docs/gallery/NAME.ipynb (git-ignored). Before a build,
  `on_pre_build` executes, the way the test does (jupytext, nbclient), every notebook whose
  executed copy is missing or older than its source, so that a clean clone builds too.
- **Command line.** `on_page_markdown` fills docs/cli.md with the help of every `azacc`
  subcommand, generated from `azacc.cli.parser()`, so that the page cannot drift from the parser.
- **Docstrings.** `EscapeLoneStars`, a Griffe extension (mkdocs.yml, mkdocstrings' options), keeps
  the docstrings' mathematical stars (the zone centre x*, a weight w̃*) from becoming Markdown
  emphasis.
- **Included files.** Pages include repository files written for GitHub (benchmarks/README.md,
  through pymdownx.snippets), where a list may follow a paragraph line directly; Python-Markdown
  needs a blank line there, which `on_config` adds (a preprocessor that runs after the snippets).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import logging
import os
import re
import tempfile
import time
from pathlib import Path

import griffe

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = ROOT / "notebooks"
GALLERY = ROOT / "docs" / "gallery"
CLI_MARKER = "<!-- azacc-cli-reference -->"

log = logging.getLogger("mkdocs.hooks.azacc")


# --- Gallery ------------------------------------------------------------------------------------


def stale_notebooks() -> list[Path]:
    """The notebooks whose executed copy in docs/gallery is missing or older than the source."""
    stale = []
    for source in sorted(NOTEBOOKS.glob("*.py")):
        executed = GALLERY / f"{source.stem}.ipynb"
        if not executed.is_file() or executed.stat().st_mtime < source.stat().st_mtime:
            stale.append(source)
    return stale


def execute_notebook(source: Path) -> float:
    """Execute one notebook as tests/test_notebooks.py does and write it to docs/gallery; seconds."""
    import jupytext
    import nbclient
    import nbformat

    start = time.perf_counter()
    notebook = jupytext.read(source)
    with tempfile.TemporaryDirectory(prefix=f"azacc-{source.stem}-") as workdir:
        client = nbclient.NotebookClient(
            notebook, timeout=600, kernel_name="python3", resources={"metadata": {"path": workdir}}
        )
        client.execute()
    GALLERY.mkdir(exist_ok=True)
    partial = GALLERY / f".{source.stem}.ipynb.partial"  # a dotfile: MkDocs never collects it
    nbformat.write(notebook, partial)
    partial.replace(GALLERY / f"{source.stem}.ipynb")
    return time.perf_counter() - start


def on_pre_build(config, **kwargs) -> None:
    stale = stale_notebooks()
    if not stale:
        return
    log.info(
        "executing %d notebook(s) whose executed copy is missing or stale: %s",
        len(stale),
        ", ".join(p.name for p in stale),
    )
    # Each notebook runs in its own kernel process: two at a time keep two cores busy.
    workers = max(1, min(2, os.cpu_count() or 1, len(stale)))
    with concurrent.futures.ThreadPoolExecutor(workers) as pool:
        for source, seconds in zip(stale, pool.map(execute_notebook, stale)):
            log.info("executed notebooks/%s in %.0f s", source.name, seconds)


# --- Command line -------------------------------------------------------------------------------


def _commands(parser: argparse.ArgumentParser, help_text: str = ""):
    """(parser, its one-line help) for the parser and every subcommand below it, depth first."""
    yield parser, help_text
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help or "" for a in action._choices_actions}
            for name, sub in action.choices.items():
                yield from _commands(sub, helps.get(name, ""))


def cli_reference() -> str:
    """Markdown: a table of the subcommands, then each one's `--help`, from `azacc.cli.parser()`."""
    from azacc.cli import parser

    columns = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "80"  # argparse wraps the help to the terminal's width
    try:
        commands = [(p.prog, h, p.format_help()) for p, h in _commands(parser())]
    finally:
        if columns is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = columns
    rows = ["| command | what it does |", "|---|---|"]
    rows += [f"| [`{prog}`](#{_anchor(prog)}) | {h} |" for prog, h, _ in commands[1:]]
    sections = [f"## {prog}\n\n{h}\n\n```text\n{text.rstrip()}\n```\n" for prog, h, text in commands]
    return "\n".join(rows) + "\n\n" + "\n".join(sections)


def _anchor(title: str) -> str:
    """The anchor Python-Markdown's toc gives a heading of plain words."""
    return re.sub(r"[\s]+", "-", title.strip().lower())


def on_page_markdown(markdown: str, page, config, files, **kwargs) -> str:
    if page.file.src_uri != "cli.md":
        return markdown
    if CLI_MARKER not in markdown:
        from mkdocs.exceptions import PluginError

        raise PluginError(f"docs/cli.md has lost its marker {CLI_MARKER}: the help has nowhere to go")
    return markdown.replace(CLI_MARKER, cli_reference())


# --- Docstrings ---------------------------------------------------------------------------------

# Code (fenced blocks, code spans) is left alone; in the rest, a star that is neither part of `**`
# nor a list marker is escaped.
_CODE = re.compile(r"(```[\s\S]*?```|`[^`\n]*`)")
_LONE_STAR = re.compile(r"(?<![*\\])\*(?!\*)")
_LIST_MARKER = re.compile(r"^[ \t]*$")


def escape_lone_stars(text: str) -> str:
    def escape(match: re.Match) -> str:
        line_start = match.string.rfind("\n", 0, match.start()) + 1
        before = match.string[line_start : match.start()]
        after = match.string[match.end() : match.end() + 1]
        return "*" if _LIST_MARKER.match(before) and after == " " else r"\*"

    parts = _CODE.split(text)
    return "".join(part if i % 2 else _LONE_STAR.sub(escape, part) for i, part in enumerate(parts))


class EscapeLoneStars(griffe.Extension):
    """Escape the docstrings' lone stars (x*, w̃*), which Markdown would read as emphasis."""

    def on_instance(self, *, obj, **kwargs) -> None:
        if obj.docstring is not None:
            obj.docstring.value = escape_lone_stars(obj.docstring.value)


# --- Included files -----------------------------------------------------------------------------

_LIST_ITEM = re.compile(r"^(?:[-*+]|\d+\.) ")


def blank_line_before_lists(lines: list[str]) -> list[str]:
    """Lines, with a blank line added where a list item follows a paragraph line directly."""
    out: list[str] = []
    for line in lines:
        previous = out[-1] if out else ""
        if (
            _LIST_ITEM.match(line)
            and previous.strip()
            and not _LIST_ITEM.match(previous)
            and not previous.startswith((" ", "\t", "#", "|", ">"))
        ):
            out.append("")
        out.append(line)
    return out


def on_config(config, **kwargs):
    import markdown

    class ListsAfterParagraphs(markdown.preprocessors.Preprocessor):
        def run(self, lines):
            return blank_line_before_lists(lines)

    class Extension(markdown.Extension):
        def extendMarkdown(self, md):
            # Below pymdownx.snippets (32) and the fenced-code preprocessors: the included text is
            # in place and code blocks are already set aside.
            md.preprocessors.register(ListsAfterParagraphs(md), "azacc_lists_after_paragraphs", 5)

    config.markdown_extensions.append(Extension())
    return config
