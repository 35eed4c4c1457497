"""The documents stay true: the README is short, links lead somewhere, the signal table is the catalogue's,
and no file of the project depends on a folder outside the checkout."""
from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from input_plugins.catalogue import CATALOGUE

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = ROOT / "docs"
SIGNAL_TABLE_HEADING = "## The signal catalogue"

#: folders that are not the project's own files (tests may name the data beside the checkout)
NOT_THE_PROJECT = {".git", ".venv", "tests", "__pycache__", ".pytest_cache", ".mypy_cache", ".ruff_cache",
                   ".hypothesis", ".import_linter_cache", "build", "screenshots", ".magupta-data"}
OUTSIDE_THE_CHECKOUT = (b"../shared", b"shared/data")

LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"^(```|~~~).*?^\1", re.MULTILINE | re.DOTALL)
INLINE_CODE = re.compile(r"`[^`\n]*`")


def documents() -> list[Path]:
    return [README, *sorted(DOCS.glob("*.md"))]


def table_after(text: str, heading: str) -> list[list[str]]:
    """The rows (cells stripped) of the first Markdown table after ``heading``, header and rule left out."""
    lines = text.splitlines()
    assert heading in lines, f"no line {heading!r}"
    rows: list[list[str]] = []
    for line in lines[lines.index(heading) + 1:]:
        if line.startswith("|"):
            rows.append([cell.strip() for cell in line.strip().strip("|").split("|")])
        elif rows:
            break
        elif line.startswith("#"):
            break
    assert len(rows) > 2, f"no table under {heading!r}"
    assert all(set(cell) <= set("-: ") for cell in rows[1]), "the second row of a table is its rule"
    return rows[2:]


def documented_signals() -> dict[str, str]:
    """Signal name -> unit, from the catalogue table of docs/input-layer.md. A row may name several signals."""
    signals: dict[str, str] = {}
    for row in table_after((DOCS / "input-layer.md").read_text(encoding="utf-8"), SIGNAL_TABLE_HEADING):
        names = re.findall(r"`([^`]+)`", row[0])
        assert names, f"a row of the signal table names no signal: {row}"
        for name in names:
            assert name not in signals, f"{name} is listed twice"
            signals[name] = row[1].strip("`")
    return signals


def test_the_signal_table_is_the_catalogue():
    documented = documented_signals()
    assert sorted(documented) == sorted(CATALOGUE), (
        f"missing from docs/input-layer.md: {sorted(set(CATALOGUE) - set(documented))}; "
        f"not in input_plugins/catalogue.py: {sorted(set(documented) - set(CATALOGUE))}")
    wrong = {name: (unit, CATALOGUE[name].unit) for name, unit in documented.items() if unit != CATALOGUE[name].unit}
    assert not wrong, f"units differ (documented, catalogue): {wrong}"


def test_the_readme_is_short_and_starts_with_the_title():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert lines[0] == "# Magupta"
    assert len(lines) <= 220, f"README.md has {len(lines)} lines; move detail into docs/"


def heading_anchors(markdown: Path) -> set[str]:
    """GitHub's anchors for the headings of a Markdown file."""
    text = FENCE.sub("", markdown.read_text(encoding="utf-8"))
    anchors = set()
    for line in text.splitlines():
        match = re.match(r"#{1,6}\s+(.*)", line)
        if match:
            title = match.group(1).strip().lower().replace("`", "")
            anchors.add(re.sub(r"[^\w\- ]", "", title).replace(" ", "-"))
    return anchors


def relative_links(markdown: Path) -> list[str]:
    text = INLINE_CODE.sub("", FENCE.sub("", markdown.read_text(encoding="utf-8")))
    return [target for target in LINK.findall(text) if not re.match(r"[a-z][a-z0-9+.-]*:", target)]


@pytest.mark.parametrize("document", documents(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_leads_to_a_file(document):
    broken = []
    for target in relative_links(document):
        path, _, anchor = target.partition("#")
        destination = (document.parent / path).resolve() if path else document
        if not destination.exists():
            shown = destination.relative_to(ROOT) if ROOT in destination.parents else destination
            broken.append(f"{target} (no {shown})")
        elif anchor and destination.suffix == ".md" and anchor not in heading_anchors(destination):
            broken.append(f"{target} (no heading #{anchor} in {destination.name})")
    assert not broken, f"{document.relative_to(ROOT)}: broken links: {broken}"


def project_files() -> list[Path]:
    files = []
    for folder, subfolders, names in os.walk(ROOT):
        subfolders[:] = [s for s in subfolders if s not in NOT_THE_PROJECT and not s.endswith(".egg-info")]
        files += [Path(folder) / name for name in names]
    return files


def test_no_file_of_the_project_reaches_outside_the_checkout():
    offenders = []
    for path in project_files():
        try:
            content = path.read_bytes()
        except OSError:
            continue
        offenders += [f"{path.relative_to(ROOT)}: {s.decode()}" for s in OUTSIDE_THE_CHECKOUT if s in content]
    assert not offenders, ("these files name a folder beside the checkout (real recordings are found through "
                           f"MAGUPTA_RECORDINGS, device facts are in docs/devices.md): {offenders}")


def test_the_table_parser_reads_several_names_to_a_row():
    text = ("## The signal catalogue\n\n| signal | unit | meaning |\n|---|---|---|\n"
            "| `a.x`, `a.y` | m | both |\n| `b` | | c |\n")
    rows = table_after(text, SIGNAL_TABLE_HEADING)
    assert rows == [["`a.x`, `a.y`", "m", "both"], ["`b`", "", "c"]]
