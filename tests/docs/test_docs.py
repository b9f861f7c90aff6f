"""The docs cannot rot: every ```python block of docs/ runs, and the site builds strictly.

Blocks of one page run in order in one namespace, inside a temporary working directory.
A block whose first line is ``# docs: no-run`` is only shown, not run (used for commands
that need hardware or hours of training).

A block fenced as ```` ```text title="Output" ```` right after a python block is what that
block prints: the test compares them (doctest rules: ``...`` stands for any text, such as a
runtime, and runs of whitespace compare equal), so a number quoted from a tutorial's output
is the number its code prints.
"""

from __future__ import annotations

import contextlib
import doctest
import io
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
FENCE = re.compile(r"^```([^\n]*)\n(.*?)^```", re.S | re.M)
OUTPUT_INFO = re.compile(r'^text\s+title="Output"\s*$')


@dataclass
class Block:
    """A runnable python block and the output the page says it prints (None: not shown)."""

    code: str
    output: str | None = None


def page_blocks(page: Path) -> list[Block]:
    """The runnable python blocks of a page, in order, each with its output block if any."""
    blocks: list[Block] = []
    last_python: Block | None = None
    for m in FENCE.finditer(page.read_text()):
        info, body = m.group(1).strip(), m.group(2)
        if info == "python":
            last_python = None
            if not body.lstrip().startswith("# docs: no-run"):
                last_python = Block(body)
                blocks.append(last_python)
        elif OUTPUT_INFO.match(info):
            if last_python is None or last_python.output is not None:
                raise AssertionError(f"{page.relative_to(ROOT)}: an Output block must follow "
                                     "a runnable python block")
            last_python.output = body
        else:
            last_python = None
    return blocks



def _pages() -> list[Path]:
    return sorted(p for p in DOCS.rglob("*.md") if page_blocks(p))


_CHECKER = doctest.OutputChecker()
_FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def output_matches(expected: str, got: str) -> bool:
    """Doctest's comparison: ``...`` matches any text, whitespace runs compare equal."""
    return _CHECKER.check_output(expected, got, _FLAGS)


def test_output_comparison_rules():
    assert output_matches("runtime ... s\nerror 2.7 cm\n", "runtime 0.53 s\nerror  2.7 cm\n")
    assert not output_matches("error 2.7 cm\n", "error 2.8 cm\n")


def test_output_block_is_attached(tmp_path):
    page = tmp_path / "p.md"
    page.write_text('```python\nprint(1)\n```\n\ntext\n\n```text title="Output"\n1\n```\n'
                    "```python\nprint(2)\n```\n")
    blocks = page_blocks(page)
    assert [(b.code, b.output) for b in blocks] == [("print(1)\n", "1\n"), ("print(2)\n", None)]


@pytest.mark.parametrize("page", _pages(), ids=lambda p: str(p.relative_to(DOCS)))
def test_page_code_blocks_run(page, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("ACSLAM_DOCS_TEST", "1")
    namespace: dict = {"__name__": "__docs__"}
    for i, block in enumerate(page_blocks(page)):
        out = io.StringIO()
        try:
            with contextlib.redirect_stdout(out):
                exec(compile(block.code, f"{page.name}[block {i}]", "exec"), namespace)
        except Exception as exc:  # pragma: no cover - the message is the point
            raise AssertionError(f"{page.relative_to(ROOT)} block {i} failed: {exc!r}") from exc
        sys.stdout.write(out.getvalue())
        if block.output is not None:
            assert output_matches(block.output, out.getvalue()), (
                f"{page.relative_to(ROOT)} block {i} prints\n{out.getvalue()}\n"
                f"but the page shows\n{block.output}"
            )


def test_mkdocs_build_strict(tmp_path):
    mkdocs = shutil.which("mkdocs", path=str(Path(sys.executable).parent)) or shutil.which("mkdocs")
    if mkdocs is None:
        pytest.skip("mkdocs is not installed (it comes with the dev extra)")
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    res = subprocess.run(
        [mkdocs, "build", "--strict", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT, capture_output=True, text=True, env=env, timeout=300,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    assert (tmp_path / "site" / "index.html").is_file()
