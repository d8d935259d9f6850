"""Every command that the README, the docs and the scripts' docstrings give runs as written
(issue #38): the script exists, its options exist, and its required arguments are given.

Commands are taken from code blocks and inline code: ``rodocp COMMAND …`` and ``python
(studies|benchmarks|tools)/NAME.py …``. Each is parsed by its own argument parser and stopped
right after parsing, so nothing runs. Upper-case words (``DATA``, ``N``, ``OUT.json``) and
``<N>`` are placeholders; ``[…]`` marks optional parts, which are checked as if given.
"""

from __future__ import annotations

import argparse
import ast
import re
import runpy
import shlex
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPTS = ("studies", "benchmarks", "tools")
STARTS = re.compile(r"(rodocp [a-z]|python3? (studies|benchmarks|tools)/)")
PARSER_FACTORIES = ("ArgumentParser", "study_parser", "rollout_parser", "protocol_parser")


def documents() -> dict[str, str]:
    """Texts that show commands: the README, the docs pages and the scripts' docstrings."""
    texts = {"README.md": (ROOT / "README.md").read_text()}
    for page in sorted((ROOT / "docs").rglob("*.md")):
        texts[str(page.relative_to(ROOT))] = page.read_text()
    for folder in SCRIPTS:
        for script in sorted((ROOT / folder).glob("*.py")):
            doc = ast.get_docstring(ast.parse(script.read_text())) or ""
            texts[str(script.relative_to(ROOT))] = doc
    return texts


def candidates(text: str):
    """Inline code spans, the lines of fenced code blocks, indented lines and ``Run:`` lines."""
    fenced = False
    text = re.sub(r"\\\n\s*", " ", text)  # a command continued on the next line
    for line in text.splitlines():
        if line.lstrip().startswith("```"):
            fenced = not fenced
            continue
        if fenced or line.startswith("    "):
            yield line.strip()
        elif line.startswith("Run:"):
            yield line[4:].strip()
        yield from re.findall(r"`([^`]+)`", line)


def commands() -> list[tuple[str, str]]:
    """(where, command) of every distinct documented command."""
    found = {}
    for where, text in documents().items():
        for snippet in candidates(text):
            # split at shell separators outside quotes
            for part in re.split(r"(?:&&|\|\||;|\|)(?=(?:[^\"']*[\"'][^\"']*[\"'])*[^\"']*$)",
                                 snippet):
                cmd = part.split(" #")[0].strip().rstrip(".,:")
                cmd = re.sub(r"\s+\([^)]*\)$", "", cmd)  # a remark: "(in a checkout of …)"
                if STARTS.match(cmd) and not re.match(r"rodocp \w+: ", cmd):  # not output
                    found.setdefault(cmd, where)
    return sorted((where, cmd) for cmd, where in found.items())


def argv_of(cmd: str) -> list[str]:
    """The command's words, with the placeholders filled in and optional brackets dropped."""
    cmd = (cmd.replace("[", " ").replace("]", " ").replace("<N>", "1").replace("…", "")
           .replace("...", ""))
    words = shlex.split(cmd)
    return ["1" if re.fullmatch(r"[A-Z]", w) else w for w in words]


class _Parsed(Exception):
    """Raised right after a script's arguments parsed."""


def check_script(path: Path, args: list[str], monkeypatch) -> str | None:
    """None if ``path`` parses ``args``; else what is wrong."""
    if not path.is_file():
        return f"{path.relative_to(ROOT)} does not exist"
    source = path.read_text()
    if not any(f in source for f in PARSER_FACTORIES):
        return f"{path.relative_to(ROOT)} has no argument parser"
    parse = argparse.ArgumentParser.parse_args

    def parse_then_stop(self, args=None, namespace=None):
        parse(self, args, namespace)
        raise _Parsed

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", parse_then_stop)
    monkeypatch.setattr(sys, "argv", [str(path), *args])
    monkeypatch.syspath_prepend(str(path.parent))
    try:
        runpy.run_path(str(path), run_name="__main__")
    except _Parsed:
        return None
    except SystemExit as exit_:
        return f"exited with {exit_.code} while parsing"
    return "ran without parsing its arguments"


def check(cmd: str, monkeypatch, capsys) -> str | None:
    argv = argv_of(cmd)
    if argv[0] == "rodocp":
        from rodocp.cli import build_parser

        if len(argv) == 2 or argv[1] == "COMMAND":  # the name of a command, not a call
            return None
        try:
            build_parser().parse_args(argv[1:])
        except SystemExit as exit_:
            if exit_.code == 0:  # --help
                return None
            return capsys.readouterr().err.strip().splitlines()[-1]
        return None
    return check_script(ROOT / argv[1], argv[2:], monkeypatch) or None


def test_the_documents_show_commands():
    found = [c for _, c in commands()]
    assert len(found) > 60
    assert any(c.startswith("rodocp compare") for c in found)
    assert any(c.startswith("python studies/control_quality.py") for c in found)


@pytest.mark.parametrize(("where", "cmd"), commands())
def test_every_documented_command_parses(where, cmd, monkeypatch, capsys):
    problem = check(cmd, monkeypatch, capsys)
    assert problem is None, f"{where}: `{cmd}`: {problem}"


@pytest.mark.parametrize("folder", ["benchmarks", "tools"])
def test_every_script_has_an_argument_parser_whose_help_does_nothing_else(folder, monkeypatch):
    for script in sorted((ROOT / folder).glob("*.py")):
        if script.name.startswith("_"):
            continue
        # --help prints and exits 0 inside the parser: nothing after it runs
        assert check_script(script, ["--help"], monkeypatch) == "exited with 0 while parsing", (
            script.name)


def test_every_script_the_documents_name_exists():
    named = {(where, path) for where, text in documents().items()
             for path in re.findall(r"\b((?:studies|benchmarks|tools)/\w+\.(?:py|sh))\b", text)}
    missing = sorted(f"{where}: {path}" for where, path in named if not (ROOT / path).is_file())
    assert not missing, missing
