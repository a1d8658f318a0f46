"""User-facing text speaks of hevopt alone: no issue numbers (users cannot look them up) and no
"the issue" in the README, the docs, the problem files, the notebooks or the package's source
(summaries, figure titles and messages come from there); the README stays a guide."""

from __future__ import annotations

import re

from conftest import ROOT

PATTERN = re.compile(r"\bissues? ?#?\d+\b|\bthe issue'?s?\b", re.IGNORECASE)


def _texts():
    for pattern in ("README.md", "docs/*.md", "problems/*.toml", "notebooks/*.ipynb",
                    "hevopt/**/*.py", "hevopt/**/*.toml", "examples/**/*"):
        for path in sorted(ROOT.glob(pattern)):
            if path.is_file():
                yield path, path.read_text(encoding="utf-8", errors="replace")


def test_no_user_facing_text_names_an_issue():
    hits = [f"{path.relative_to(ROOT)}:{text.count(chr(10), 0, m.start()) + 1}: {m.group(0)}"
            for path, text in _texts() for m in PATTERN.finditer(text)]
    assert hits == []


def test_the_pattern_finds_what_it_must():
    for bad in ("see issue 4", "Issue #12", "issues 5", "the issue's targets"):
        assert PATTERN.search(bad), bad
    assert not PATTERN.search("an issue of the gear set")


def test_readme_is_a_guide():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.encode()) <= 15_500
    for link in re.findall(r"\]\((docs/[^)]+)\)", text):
        assert (ROOT / link).is_file(), link
