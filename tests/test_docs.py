"""The documentation cannot drift from the code: the site builds with `--strict` (a broken link or a missing page
fails), and every Python block of the README and of the docs pages runs as a script, in order, one folder per page.

A block whose first line is `# file: NAME.py` is written as that file (a module the page's later blocks and
commands import) instead of being run. In the tutorial and the extending page the `bash` blocks run too, with the
venv's `dexvil`; elsewhere they show commands too long to run here, so every `dexvil` command in them is checked
against the CLI instead: its subcommand exists and each flag it shows is one that subcommand has.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
RUN_SHELL = {"tutorial.md", "extending.md"}
BLOCK = re.compile(r"^```(\w+)[^\n]*\n(.*?)^```", re.M | re.S)
FILE = re.compile(r"# file: ([\w./-]+)\n")
GLOBAL_VALUES = {"--gl", "--executor", "--ray-address"}


def blocks(page: Path) -> list[tuple[str, str]]:
    """The page's (language, code) blocks that the test runs, in order."""
    languages = {"python", "bash"} if page.name in RUN_SHELL else {"python"}
    return [(language, code) for language, code in BLOCK.findall(page.read_text()) if language in languages]


def test_the_site_builds_strict(tmp_path):
    mkdocs = shutil.which("mkdocs", path=str(Path(sys.executable).parent))
    assert mkdocs, "mkdocs is not installed: pip install -e '.[docs]'"
    done = subprocess.run([mkdocs, "build", "--strict", "--site-dir", str(tmp_path / "site")], cwd=ROOT,
                          capture_output=True, text=True, env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert done.returncode == 0, done.stderr[-3000:]
    assert (tmp_path / "site" / "api" / "index.html").read_text().count('class="doc doc-object') > 50, \
        "the API reference was generated from the docstrings"


@pytest.mark.parametrize("page", [page for page in PAGES if blocks(page)], ids=lambda page: page.name)
def test_the_code_blocks_of_a_page_run(page, tmp_path):
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
           "PYTHONPATH": str(tmp_path)}
    for number, (language, code) in enumerate(blocks(page)):
        named = FILE.match(code)
        if named:
            (tmp_path / named.group(1)).write_text(code)
            continue
        script = tmp_path / f"block_{number}.{'py' if language == 'python' else 'sh'}"
        script.write_text(code)
        command = [sys.executable, script.name] if language == "python" else ["bash", "-euo", "pipefail", script.name]
        done = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, env=env, timeout=900)
        assert done.returncode == 0, f"{page.name}, block {number}:\n{code}\n{done.stdout[-2000:]}{done.stderr[-3000:]}"


def shown_commands() -> list[tuple[str, str]]:
    """(page, command line) of every `dexvil` command in the bash blocks that are not run."""
    commands = []
    for page in PAGES:
        if page.name in RUN_SHELL:
            continue
        for language, code in BLOCK.findall(page.read_text()):
            if language == "bash":
                lines = code.replace("\\\n", " ").splitlines()
                commands += [(page.name, line.strip()) for line in lines if line.strip().startswith("dexvil ")]
    return commands


def _subcommand(parser: argparse.ArgumentParser, words: list[str]) -> tuple[argparse.ArgumentParser, list[str]]:
    """The parser of the (nested) subcommand that `words` name, and the words after it."""
    while True:
        choices = next((action.choices for action in parser._actions
                        if isinstance(action, argparse._SubParsersAction)), None)
        if not choices or not words or words[0] not in choices:
            return parser, words
        parser, words = choices[words[0]], words[1:]


def test_every_command_the_docs_show_has_the_flags_they_show():
    from dexvil.cli.commands import _parser

    parser, commands, wrong = _parser(), shown_commands(), []
    assert len(commands) > 20, "the pages show dexvil commands"
    for page, line in commands:
        words = shlex.split(re.sub(r"[\[\]]|#.*", " ", line))[1:]
        start = 0
        while start < len(words) and words[start] in parser._option_string_actions:  # global options first
            start += 2 if words[start] in GLOBAL_VALUES else 1
        words = words[start:]
        if words[:1] == ["train"] and words[1:2] and words[1].startswith("-"):
            words.insert(1, "bc")  # `train --config RUN …`: the stored run's algorithm (these runs are BC's)
        command, rest = _subcommand(parser, words)
        if command is parser or any(isinstance(action, argparse._SubParsersAction) for action in command._actions):
            wrong.append(f"{page}: `{line}` names no command")
            continue
        flags = {word.split("=")[0].rstrip(",") for word in rest if word.startswith("--")}
        wrong += [f"{page}: `{line}`: {command.prog} has no {flag}" for flag in sorted(flags)
                  if flag not in command._option_string_actions]
    assert not wrong, "\n".join(wrong)
