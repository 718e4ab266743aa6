"""Every citation of a document in the repository points at a file and a section that exist.

A reader of the repository alone must be able to follow every reference (docs/model.md, the
introduction: "Citing this page"). The scan covers the code, the tests, the scenario files and
the docs (*.py, *.toml, *.md). It recognises:

- a repository path ``docs/<file>.md`` or ``tests/<...>.py``, which must exist; after a ``.md``
  path an optional section: ``section 5``, ``sections 2, 7 and 9``, ``section 3.1``, the
  section sign and a number, or a quoted heading (``"Layers"``, ``("Time")``, ``sections "A"
  and "B"``). A number must begin a heading of that file (``## 5. Error model``, ``### 3.1
  Wind``); a quoted text must begin one (case and backticks ignored);
- a bare ``<name>.md``, which must be the name of a Markdown file somewhere in the repository;
- any mention of the design notes that lived outside the repository (MODEL, ARCHITECTURE and
  STYLE, each a ``.md`` file in capitals): always an error (their content is in docs/model.md,
  docs/architecture.md and docs/decisions.md).

A citation may wrap over lines of a comment or docstring: lines are joined (leading spaces and
``#`` dropped) before the scan.
"""

from __future__ import annotations

import bisect
import re
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCANNED_SUFFIXES = (".py", ".toml", ".md")
SKIPPED_DIRS = {"__pycache__", "runs", "build", "dist", "node_modules"}

_REF = r"""(?:\u00a7\s*)?(?:\d+(?:\.\d+)*|"(?=[\w`])[^"]{1,160}")"""
_SEP = r"(?:\s*,\s*and\s+|\s*,\s*|\s+and\s+)"
PATH_RE = re.compile(r"(?<![\w/.-])((?:docs|tests)/[\w./-]*\w\.(?:md|py))")
SECTION_RE = re.compile(
    r"`?[,:]?\s*\(?\s*(?:"
    rf"(?:sections?\s+|\u00a7\s*)(?P<refs>{_REF}(?:{_SEP}{_REF})*)"
    r"""|(?P<quoted>"(?=[\w`])[^"]{1,160}"(?:"""
    rf"""{_SEP}"(?=[\w`])[^"]{{1,160}}")*)"""
    r")"
)
BARE_RE = re.compile(r"(?<![\w/.-])([\w-]+\.md)\b")
OUTSIDE_RE = re.compile(r"(?<![\w-])(?:MODEL|ARCHITECTURE|STYLE)\.md\b")
HEADING_RE = re.compile(r"^#{1,6}\s+(.*?)\s*#*\s*$")
NUMBER_RE = re.compile(r"^(\d+(?:\.\d+)*)\.?(?:\s|$)")
FENCE_RE = re.compile(r"^\s*(```|~~~)")


@dataclass(frozen=True)
class Citation:
    """One reference to a document: where it is, what it names."""

    source: Path  # the citing file, relative to the root
    line: int  # 1-based line of the citation's start
    target: str  # the cited path (relative to the root) or bare name
    sections: tuple[str, ...]  # section numbers or quoted heading texts; () = the whole file


def scanned_files(root: Path) -> list[Path]:
    """Every *.py, *.toml and *.md file under root, outside hidden and generated folders."""
    found = []
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root)
        skipped = (
            p.startswith(".") or p in SKIPPED_DIRS or p.endswith(".egg-info") for p in rel.parts
        )
        if any(skipped):
            continue
        if path.is_file() and path.suffix in SCANNED_SUFFIXES:
            found.append(path)
    return found


def joined_lines(text: str) -> tuple[str, list[int]]:
    """The text with its lines joined by spaces (continuation indentation and ``#`` dropped),
    and the offset at which each original line starts in it."""
    parts: list[str] = []
    starts: list[int] = []
    size = 0
    for i, line in enumerate(text.split("\n")):
        piece = line if i == 0 else re.sub(r"^[ \t]*(?:#+[ \t]*)?", "", line)
        if i > 0:
            parts.append(" ")
            size += 1
        starts.append(size)
        parts.append(piece)
        size += len(piece)
    return "".join(parts), starts


def _section_refs(text: str) -> tuple[str, ...]:
    return tuple(m.lstrip("\u00a7").strip().strip('"') for m in re.findall(_REF, text))


def citations_in(path: Path, root: Path) -> tuple[list[Citation], list[str]]:
    """The citations in one file, and its mentions of the outside design notes (as errors)."""
    text, starts = joined_lines(path.read_text(encoding="utf-8"))
    rel = path.relative_to(root)

    def line_of(offset: int) -> int:
        return bisect.bisect_right(starts, offset)

    found: list[Citation] = []
    for m in PATH_RE.finditer(text):
        sections: tuple[str, ...] = ()
        if m.group(1).endswith(".md"):
            sec = SECTION_RE.match(text, m.end())
            if sec is not None:
                sections = _section_refs(sec.group("refs") or sec.group("quoted"))
        found.append(Citation(rel, line_of(m.start()), m.group(1), sections))
    for m in BARE_RE.finditer(text):
        found.append(Citation(rel, line_of(m.start()), m.group(1), ()))
    outside = [
        f"{rel}:{line_of(m.start())}: {m.group(0)} is not in the repository; cite docs/<file>.md"
        for m in OUTSIDE_RE.finditer(text)
    ]
    return found, outside


def headings(path: Path) -> list[str]:
    """The heading texts of a Markdown file (outside fenced code blocks)."""
    result = []
    fenced = False
    for line in path.read_text(encoding="utf-8").splitlines():
        if FENCE_RE.match(line):
            fenced = not fenced
            continue
        m = HEADING_RE.match(line)
        if m and not fenced:
            result.append(m.group(1))
    return result


def _plain(text: str) -> str:
    return " ".join(text.replace("`", "").split()).casefold()


def section_exists(section: str, heading_texts: list[str]) -> bool:
    """A number begins a heading's numbering; a quoted text begins a heading."""
    if re.fullmatch(r"\d+(?:\.\d+)*", section):
        return any((m := NUMBER_RE.match(h)) and m.group(1) == section for h in heading_texts)
    return any(_plain(h).startswith(_plain(section)) for h in heading_texts)


def problems(root: Path) -> list[str]:
    """Every citation under root that names a missing file or section, and every mention of
    the outside design notes."""
    files = scanned_files(root)
    md_names = {p.name for p in files if p.suffix == ".md"}
    errors: list[str] = []
    for path in files:
        cites, outside = citations_in(path, root)
        errors += outside
        for c in cites:
            where = f"{c.source}:{c.line}: {c.target}"
            if "/" not in c.target:
                if c.target not in md_names and not OUTSIDE_RE.fullmatch(c.target):
                    errors.append(f"{where}: no Markdown file of that name in the repository")
                continue
            target = root / c.target
            if not target.is_file():
                errors.append(f"{where}: no such file")
                continue
            heading_texts = headings(target) if c.sections else []
            errors += [
                f"{where}: no section {s!r} (headings: {heading_texts})"
                for s in c.sections
                if not section_exists(s, heading_texts)
            ]
    return errors


# --- the real tree -------------------------------------------------------------------------


def test_every_citation_in_the_repository_resolves() -> None:
    found = problems(ROOT)
    assert found == [], "\n".join(found)


def test_the_scan_sees_the_repository_s_citations() -> None:
    """Guards the guard: the real tree's citations are found (a scan that found none would
    pass the test above vacuously)."""
    cites = [c for p in scanned_files(ROOT) for c in citations_in(p, ROOT)[0]]
    model = [c for c in cites if c.target == "docs/model.md" and c.sections]
    assert len(model) >= 20
    assert any(c.source == Path("agents/backstepping.py") for c in model)
    assert any(c.target.startswith("tests/") for c in cites)


# --- the checker itself, on a fixture tree ---------------------------------------------------

MD = ".md"  # so that this file's own fixtures are not citations of the real tree
TESTS = "tests"

GOOD_DOC = """# Model

## 1. Conventions
### 3.1 Wind
## Layers (`swarm/`)

```
# 9. not a heading: inside a fence
```
"""


def _tree(tmp_path: Path, code: str) -> Path:
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / f"model{MD}").write_text(GOOD_DOC, encoding="utf-8")
    (tmp_path / "tests" / "unit").mkdir(parents=True)
    (tmp_path / "tests" / "unit" / "test_x.py").write_text("", encoding="utf-8")
    (tmp_path / f"README{MD}").write_text("# Readme\n", encoding="utf-8")
    (tmp_path / "code.py").write_text(code, encoding="utf-8")
    return tmp_path


def test_good_citations_pass(tmp_path: Path) -> None:
    code = (
        f'"""The plant (docs/model{MD}, section 1; docs/model{MD} \u00a73.1; `docs/model{MD}`,\n'
        f'    sections 1 and 3.1; docs/model{MD} ("Layers"); docs/model{MD}, "Layers";\n'
        f'    {TESTS}/unit/test_x.py; README{MD}).\n"""\n'
        f"# wrapped: docs/model{MD}, section\n"
        f"#   3.1, and the whole docs/model{MD}.\n"
    )
    assert problems(_tree(tmp_path, code)) == []


def test_bad_citations_fail(tmp_path: Path) -> None:
    code = (
        f"# docs/model{MD}, section 2\n"  # no section 2
        f"# docs/model{MD} section 9\n"  # 9 is inside a code fence only
        f"# docs/model{MD}, sections 1 and 4\n"  # 4 missing
        f'# docs/model{MD} ("Time")\n'  # no such heading
        f"# docs/faults{MD}\n"  # no such file
        f"# {TESTS}/unit/test_y.py\n"  # no such test
        f"# NOTES{MD}\n"  # no such bare name
        f"# MODEL{MD} section 1, STYLE{MD} 4, /elsewhere/ARCHITECTURE{MD}\n"
    )
    found = problems(_tree(tmp_path, code))
    expected = [
        (1, "no section '2'"),
        (2, "no section '9'"),
        (3, "no section '4'"),
        (4, "no section 'Time'"),
        (5, "no such file"),
        (6, "no such file"),
        (7, "no Markdown file of that name"),
    ]
    for line, reason in expected:
        assert any(e.startswith(f"code.py:{line}:") and reason in e for e in found), (line, found)
    outside = [e for e in found if "is not in the repository" in e]
    assert [e.split(":")[2].split()[0] for e in outside] == [
        f"MODEL{MD}",
        f"STYLE{MD}",
        f"ARCHITECTURE{MD}",
    ]
    assert len(found) == len(expected) + len(outside)


def test_a_citation_wrapped_over_comment_lines_is_read_whole(tmp_path: Path) -> None:
    code = f'# see docs/model{MD}, section\n#   2 of it\nx = 1  # and "Con\n'
    found = problems(_tree(tmp_path, code))
    assert len(found) == 1 and "code.py:1:" in found[0] and "no section '2'" in found[0]
