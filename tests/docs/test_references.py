"""Every path the repository cites exists in the repository.

A user's clone has only the tracked files, so a comment, docstring or page that points to a
file must point to one of them: the paper-reading page and its sections
(``docs/paper-reading.md#units-and-scale``), the developer conventions, another page. Checked
here, over every tracked text file:

* no citation of notes kept outside the repository (``PAPER-NOTES``, ``CONVENTIONS.md``,
  ``/work/shared``, ``../shared``);
* every ``docs/....md`` path (with its ``#anchor``, if any) names a page that exists and a
  heading of that page;
* every relative link of a Markdown file (``[text](target)``) resolves from the file's
  folder, and its ``#anchor`` is a heading of the target page.
"""

from __future__ import annotations

import re
import subprocess
import unicodedata
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TEXT_SUFFIXES = {".py", ".md", ".toml", ".yml", ".yaml", ".txt", ".cfg", ".ini", ".json", ""}
# Names of notes that live outside the repository.
OUTSIDE = re.compile(r"PAPER-NOTES|CONVENTIONS\.md|/work/shared|\.\./shared\b|\bshared/seeds\b")
DOCS_PATH = re.compile(r"\bdocs/[\w./-]*?\.md(?:#[\w-]+)?")
MD_LINK = re.compile(r"!?\[[^\]\n]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
HEADING = re.compile(r"^#{1,6}\s+(.+?)\s*#*\s*$", re.M)
THIS_FILE = Path(__file__).resolve().relative_to(ROOT).as_posix()


def tracked_text_files() -> list[Path]:
    out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True)
    files = []
    for name in out.stdout.decode().split("\0"):
        path = ROOT / name
        if not name or not path.is_file() or name == THIS_FILE:
            continue
        if path.suffix in TEXT_SUFFIXES or path.name == "Makefile":
            files.append(path)
    return files


def slug(title: str) -> str:
    """The anchor Python-Markdown's ``toc`` extension gives a heading (mkdocs' default)."""
    text = re.sub(r"`([^`]*)`", r"\1", title)
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", text)
    text = unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode()
    text = re.sub(r"[^\w\s-]", "", text).strip().lower()
    return re.sub(r"[-\s]+", "-", text)


@cache
def anchors(page: Path) -> frozenset[str]:
    text = FENCE.sub("", page.read_text(encoding="utf-8"))
    return frozenset(slug(m.group(1)) for m in HEADING.finditer(text))


def _shown(path: Path, root: Path) -> str:
    return path.relative_to(root).as_posix() if path.is_relative_to(root) else str(path)


def check_target(path: Path, anchor: str | None, where: str, root: Path = ROOT) -> str | None:
    """A problem with a cited ``path#anchor`` (None when it resolves)."""
    if not path.exists():
        return f"{where}: {_shown(path, root)} does not exist"
    if anchor and path.suffix == ".md" and anchor not in anchors(path):
        return f"{where}: no heading '#{anchor}' in {_shown(path, root)}"
    return None


def problems(path: Path, root: Path = ROOT) -> list[str]:
    """Every citation of ``path`` that does not resolve inside ``root``."""
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        return []
    rel = _shown(path, root)
    found = []
    for i, line in enumerate(text.splitlines(), 1):
        where = f"{rel}:{i}"
        for m in OUTSIDE.finditer(line):
            found.append(f"{where}: cites {m.group(0)!r}, which is not in the repository")
        for m in DOCS_PATH.finditer(line):
            target, _, anchor = m.group(0).partition("#")
            if "*" in target or "{" in target:
                continue
            problem = check_target(root / target, anchor or None, where, root)
            if problem:
                found.append(problem)
    if path.suffix == ".md":
        body = FENCE.sub(lambda m: "\n" * m.group(0).count("\n"), text)
        for i, line in enumerate(body.splitlines(), 1):
            for m in MD_LINK.finditer(re.sub(r"`[^`]*`", "", line)):
                link = m.group(1)
                if re.match(r"^[a-z][a-z0-9+.-]*:", link, re.I):  # http:, mailto:, ...
                    continue
                target, _, anchor = link.partition("#")
                dest = path if not target else (path.parent / target).resolve()
                problem = check_target(dest, anchor or None, f"{rel}:{i}", root)
                if problem:
                    found.append(problem)
    return found


def test_slug_matches_toc_extension():
    assert slug("Units and scale") == "units-and-scale"
    assert slug("Effective sample size and population") == "effective-sample-size-and-population"
    assert slug("Tutorial 1: FastSLAM, CESLAM") == "tutorial-1-fastslam-ceslam"
    assert slug("`acslam train`") == "acslam-train"


def test_checker_finds_bad_references(tmp_path):
    """The checks fire on what they are meant to catch (a check that cannot fail checks
    nothing)."""
    page = ROOT / "docs" / "paper-reading.md"
    assert check_target(page, "units-and-scale", "x") is None
    assert check_target(page, "no-such-section", "x") is not None
    assert check_target(ROOT / "docs" / "no-such-page.md", None, "x") is not None
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "paper-reading.md").write_text("# Reading\n\n## Units and scale\n")
    bad = tmp_path / "bad.md"
    bad.write_text(
        "See PAPER-NOTES and [a page](missing.md), [a section](#nowhere),\n"
        "docs/paper-reading.md#not-a-heading and [ok](#fine),\n"
        "docs/paper-reading.md#units-and-scale.\n\n## Fine\n"
    )
    found = problems(bad, root=tmp_path)
    assert any("PAPER-NOTES" in p for p in found)
    assert any("missing.md" in p for p in found)
    assert any("#nowhere" in p for p in found)
    assert any("#not-a-heading" in p for p in found)
    assert not any("#fine" in p or "#units-and-scale" in p for p in found)
    assert len(found) == 4, found


def test_cited_paths_exist():
    files = tracked_text_files()
    assert len(files) > 50  # the listing worked
    found = [problem for path in files for problem in problems(path)]
    assert not found, "\n".join(found)
