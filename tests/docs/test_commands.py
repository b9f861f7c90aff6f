"""The docs show only command lines that work.

Every ``acslam NAME ...``, ``python -m acslam_gym.scripts.NAME ...`` and ``python
scripts/NAME.py ...`` line of README.md and docs/**/*.md (code blocks, and inline code in
the text) is parsed, without running it, by the parser the command itself uses
(``acslam_gym.scripts._parsers.build_parser``): the command exists, every option exists
under its current spelling (the hidden spellings kept for old result files do not count),
every value is one the option accepts, ``--out`` names a folder, and the options a command
requires are given.

What a reader fills in is not checked as a value: an upper-case placeholder (``VAR``,
``S``, ``N``, ``NAME``) or the option's own metavar; the option itself still must exist.
Input files the reader brings (``--dataset-dir MRCLAM_Dataset1``, ``--lowlevel-model
runs/.../model.zip``, a ``.png`` map) are made as empty stand-ins in a temporary folder, so
the parse checks the option and the form, not what is on this machine. The raw result
files under docs/results/ are records of what was run and are not checked here.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import re
import shlex
from dataclasses import dataclass
from pathlib import Path

import pytest
from acslam_gym.scripts import _common, _parsers
from acslam_gym.scripts.cli import COMMANDS
from acslam_gym.scripts.cli import build_parser as build_top_parser

ROOT = Path(__file__).resolve().parents[2]
FENCE = re.compile(r"^```([^\n]*)\n(.*?)^```", re.S | re.M)
SHELL_FENCES = {"", "bash", "sh", "shell", "console", "text"}
INLINE = re.compile(r"`([^`]+)`")
START = re.compile(r"^(acslam\s|acslam$|python -m acslam_gym\b|python scripts/)")
PLACEHOLDER = re.compile(r"^[A-Z][A-Z0-9_]*$")
INPUT_TYPES = {"existing_file", "existing_path", "existing_dir", "map_arg"}
FILE_SUFFIX = re.compile(r"\.(json|png|md|txt|npz|zip|gif|mp4|csv|pkl|yaml|yml)$")


@dataclass(frozen=True)
class Command:
    where: str  # file:line
    text: str
    inline: bool  # from running text (a mention may name the command alone)


def doc_pages() -> list[Path]:
    pages = [ROOT / "README.md"]
    pages += sorted(p for p in (ROOT / "docs").rglob("*.md")
                    if p.relative_to(ROOT / "docs").parts[0] != "results")
    return [p for p in pages if p.is_file()]


def _line_of(text: str, pos: int) -> int:
    return text.count("\n", 0, pos) + 1


def extract(page: Path) -> list[Command]:
    """The command lines of a page: shell lines of its code blocks (with ``\\``
    continuations and ``$`` prompts) and inline code that starts like a command."""
    text = page.read_text(encoding="utf-8")
    rel = page.relative_to(ROOT).as_posix() if page.is_relative_to(ROOT) else page.name
    found: list[Command] = []
    for m in FENCE.finditer(text):
        if m.group(1).strip() not in SHELL_FENCES:
            continue
        first = _line_of(text, m.start(2))
        pending, start = "", first
        for i, line in enumerate(m.group(2).splitlines()):
            line = line.strip()
            if not pending:
                start = first + i
                line = line[2:] if line.startswith("$ ") else line
            if line.endswith("\\"):
                pending += line[:-1].rstrip() + " "
                continue
            full, pending = pending + line, ""
            if START.match(full):
                found.append(Command(f"{rel}:{start}", full, inline=False))
    prose = FENCE.sub(lambda m: "\n" * m.group(0).count("\n"), text)
    for m in INLINE.finditer(prose):
        span = " ".join(m.group(1).split())
        if START.match(span):
            found.append(Command(f"{rel}:{_line_of(prose, m.start())}", span, inline=True))
    return found


def _resolve(cmd: Command) -> tuple[str | None, list[str]]:
    """(script module name or None for the top-level ``acslam`` parser, its argv)."""
    tokens = shlex.split(cmd.text, comments=True)
    if tokens[0] == "acslam":
        rest = tokens[1:]
    elif tokens[:2] == ["python", "-m"]:
        module = tokens[2]
        if module in ("acslam_gym.scripts.cli", "acslam_gym.scripts"):
            rest = tokens[3:]
        else:
            assert module.startswith("acslam_gym.scripts."), f"{cmd.where}: no command {module}"
            name = module.rsplit(".", 1)[1]
            return ("", []) if PLACEHOLDER.match(name) else (name, tokens[3:])
    else:  # python scripts/NAME.py
        name = Path(tokens[1]).stem
        if name == "cli":
            rest = tokens[2:]
        else:
            return name, tokens[2:]
    if not rest or rest[0].startswith("-"):
        return None, rest
    name = rest[0]
    if PLACEHOLDER.match(name):
        return "", []
    if "|" in rest:  # "acslam demo | table1 | ...": a list of command names
        names = [t for t in rest if t != "|"]
        unknown = [n for n in names if n not in COMMANDS and not n.startswith("...")]
        assert not unknown, f"{cmd.where}: no such acslam command(s) {unknown}"
        return "", []
    assert name in COMMANDS, f"{cmd.where}: no acslam command {name!r} (have {sorted(COMMANDS)})"
    return COMMANDS[name][0], rest[1:]


def _actions(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    return dict(parser._option_string_actions)


def _type_name(action: argparse.Action) -> str:
    item = getattr(action, "item_type", None)
    return getattr(action.type or item, "__name__", "") if (action.type or item) else ""


def check(cmd: Command, tmp: Path) -> list[str]:
    """Problems with ``cmd`` (empty when its command and options parse)."""
    try:
        module, argv = _resolve(cmd)
    except AssertionError as exc:
        return [str(exc)]
    if module == "":
        return []
    if module is None:
        parser = build_top_parser()
        if not argv:
            return []
    else:
        if module not in _parsers.PARSERS:
            return [f"{cmd.where}: {module!r} has no parser in acslam_gym.scripts._parsers"]
        parser = _parsers.build_parser(module, prog=f"acslam {module}")
        if cmd.inline and not argv:  # a mention of the command by name
            return []
    problems: list[str] = []
    options = _actions(parser)
    kept: list[str] = []
    i = 0
    while i < len(argv):
        token = argv[i]
        if not token.startswith("-") or token == "-":
            kept.append(token)
            i += 1
            continue
        opt, eq, value = token.partition("=")
        action = options.get(opt)
        if action is None:
            problems.append(f"{cmd.where}: `{cmd.text}`: no option {opt}")
            i += 1
            continue
        if action.help == argparse.SUPPRESS:
            shown = next((o for o in options if options[o].dest == action.dest
                          and options[o].help != argparse.SUPPRESS), action.dest)
            problems.append(f"{cmd.where}: `{cmd.text}`: {opt} is an old spelling; use {shown}")
        i += 1
        if action.nargs == 0:
            kept.append(opt)
            continue
        if eq:
            values = [value]
        elif action.nargs in ("+", "*") or (isinstance(action.nargs, int) and action.nargs > 1):
            values = []
            while i < len(argv) and not argv[i].startswith("-"):
                values.append(argv[i])
                i += 1
        else:
            values = argv[i:i + 1]
            i += 1
        metavars = action.metavar if isinstance(action.metavar, tuple) else (action.metavar,)
        kind = _type_name(action)
        if kind not in INPUT_TYPES and any(PLACEHOLDER.match(v) or v in metavars or "..." in v
                                           for v in values):
            continue  # the reader's value: the option exists, that is what is checked
        if kind == "out_folder" and any(FILE_SUFFIX.search(v) for v in values):
            problems.append(f"{cmd.where}: `{cmd.text}`: --out names a folder, not {values}")
        if kind in INPUT_TYPES:
            values = [_stand_in(v, kind, tmp) for v in values]
        kept += [opt, *values]
    if problems:
        return problems
    err = io.StringIO()
    cwd, recorded = os.getcwd(), _common._CURRENT
    try:
        os.chdir(tmp)
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            if module is None:
                parser.parse_args(kept)
            else:  # the command's own parse: its parser and the checks after it
                _parsers.parse_args(module, kept, prog=f"acslam {module}")
    except SystemExit as exc:
        if exc.code not in (0, None):
            return [f"{cmd.where}: `{cmd.text}` does not parse: {err.getvalue().strip()}"]
    finally:
        os.chdir(cwd)
        _common._CURRENT = recorded  # parse_args records the command line; undo that
    return []


def _stand_in(value: str, kind: str, tmp: Path) -> str:
    """An input path: the repository's file if it has one, else an empty stand-in."""
    if kind == "map_arg" and "," in value:  # a list of maps: each stood in on its own
        return ",".join(_stand_in(v, kind, tmp) for v in value.split(","))
    if kind == "map_arg" and not re.search(r"\.(png|pgm|yaml|yml)$", value):
        return value  # a preset name
    if (ROOT / value).exists():
        return str(ROOT / value)
    path = tmp / value
    if kind == "existing_dir" or (kind == "existing_path" and not Path(value).suffix):
        path.mkdir(parents=True, exist_ok=True)
    else:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.touch()
    return str(path)


def all_commands() -> list[Command]:
    return [c for page in doc_pages() for c in extract(page)]


def test_docs_show_commands():
    cmds = all_commands()
    assert len(cmds) > 20, "the extraction found too few commands"
    assert any(c.text.startswith("acslam ") for c in cmds)


def test_every_documented_command_parses(tmp_path):
    found = [p for c in all_commands() for p in check(c, tmp_path)]
    assert not found, "\n".join(found)


@pytest.mark.parametrize("text, problem", [
    ("acslam no-such-command", "no acslam command"),
    ("acslam table1 --no-such-option 3", "no option --no-such-option"),
    ("acslam table1 --seeds zero", "does not parse"),
    ("acslam table1 --runs 3", "old spelling"),
    ("acslam bench-slam --out results.json", "names a folder"),
    ("acslam replay --format npz --dataset-dir log.npz", "--filter"),
])
def test_checker_rejects(tmp_path, text, problem):
    found = check(Command("x.md:1", text, inline=False), tmp_path)
    assert found and problem in found[0], found


@pytest.mark.parametrize("text", [
    "acslam table1 --seeds 3 --heading-noise VAR --out runs/t",
    "python -m acslam_gym.scripts.reproduce_table1 --seeds 3",
    "acslam replay --format mrclam --dataset-dir MRCLAM_Dataset1 --filter acslam",
    "acslam replay --format mrclam --dataset-dir ds6 ds7 --all-robots --filters fastslam2,acslam",
    "acslam replay --format mrclam --dataset-dir DIR --filter acslam",
    "acslam --version",
    "acslam demo --help",
])
def test_checker_accepts(tmp_path, text):
    assert check(Command("x.md:1", text, inline=False), tmp_path) == []


def test_extraction(tmp_path):
    page = tmp_path / "p.md"
    page.write_text("Run `acslam table1 --seeds 3` or\n\n```bash\n$ acslam demo \\\n"
                    "    --map sparse   # a comment\npython -m acslam_gym.scripts.soak\n```\n")
    cmds = extract(page)
    assert [c.text for c in cmds] == [
        "acslam demo --map sparse   # a comment", "python -m acslam_gym.scripts.soak",
        "acslam table1 --seeds 3"]


#: Module forms that do not exist since the packages install under acslam_gym.
REMOVED_FORMS = re.compile(r"python\s+-m\s+(scripts|envs|agents)\.")


def test_no_removed_module_forms():
    found = []
    for page in doc_pages():
        for i, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
            if REMOVED_FORMS.search(line):
                found.append(f"{page.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not found, "use `acslam NAME` or `python -m acslam_gym.scripts.NAME`:\n" + \
        "\n".join(found)
