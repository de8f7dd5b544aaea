"""The README stays a page a newcomer reads (at most 300 lines: the two commands, two examples, links), and every
relative link of the README and of docs/ reaches a file, and a heading of it where the link names one."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped (but - and _), spaces to hyphens."""
    text = heading.strip().lower().replace("`", "")
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)  # a '#' line in a code block is no heading
    return {_slug(m) for m in re.findall(r"^#{1,6} (.+)$", text, flags=re.M)}


def test_the_readme_is_at_most_300_lines_and_names_the_two_commands():
    text = (ROOT / "README.md").read_text()
    assert text.count("\n") <= 300
    assert "make demo" in text and "make test" in text


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_relative_link_reaches_its_file_and_heading(page):
    broken = []
    for target in LINK.findall(re.sub(r"```.*?```", "", page.read_text(), flags=re.S)):
        if re.match(r"[a-z]+:", target):  # http:, https:, mailto:
            continue
        path, _, anchor = target.partition("#")
        file = (page.parent / path).resolve() if path else page
        if not file.exists():
            broken.append(f"{target}: no file {file}")
        elif anchor and file.suffix == ".md" and anchor not in _anchors(file):
            broken.append(f"{target}: no heading '{anchor}' in {file.name}")
    assert broken == []


def test_the_slug_rule_on_known_headings():
    assert _slug("What `make demo` prints and writes") == "what-make-demo-prints-and-writes"
    assert _slug("Planning for the tolerance, and what it costs") == "planning-for-the-tolerance-and-what-it-costs"
    assert _slug("sensing (`uav_isac_ros/nodes/sensing.py`)") == "sensing-uav_isac_rosnodessensingpy"
