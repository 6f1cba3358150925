"""The documentation: the generated configuration table is current, and every relative link
(and its #anchor, for Markdown targets) in README.md and docs/*.md leads somewhere."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
DOCS = [REPO_ROOT / "README.md", *sorted((REPO_ROOT / "docs").glob("*.md"))]

FENCE = re.compile(r"^(```|~~~).*?^\1[^\n]*$", flags=re.M | re.S)
CODE_SPAN = re.compile(r"(`+)(?!`).*?(?<!`)\1(?!`)", flags=re.S)
COMMENT = re.compile(r"<!--.*?-->", flags=re.S)
MARKDOWN_LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
HTML_LINK = re.compile(r"<(?:img|a)\b[^>]*?\b(?:src|href)=\"([^\"]+)\"", flags=re.I)
HEADING = re.compile(r"^#{1,6}\s+(.*?)\s*#*\s*$", flags=re.M)


def _config_table_module():
    spec = importlib.util.spec_from_file_location("config_table", REPO_ROOT / "docs" / "config_table.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _prose(text: str) -> str:
    """The text without fenced code blocks, code spans and HTML comments."""
    return CODE_SPAN.sub("", FENCE.sub("", COMMENT.sub("", text)))


def _anchors(path: Path) -> set[str]:
    """GitHub's heading anchors of a Markdown file (lower case, punctuation dropped, spaces to
    hyphens, repeats numbered)."""
    seen: dict[str, int] = {}
    anchors = set()
    for heading in HEADING.findall(FENCE.sub("", path.read_text(encoding="utf-8"))):
        slug = re.sub(r"[^\w\- ]", "", heading.lower()).replace(" ", "-")
        count = seen.get(slug, 0)
        seen[slug] = count + 1
        anchors.add(slug if count == 0 else f"{slug}-{count}")
    return anchors


def _links(path: Path) -> list[str]:
    prose = _prose(path.read_text(encoding="utf-8"))
    return MARKDOWN_LINK.findall(prose) + HTML_LINK.findall(prose)


def test_config_table_is_generated_from_driving_config():
    module = _config_table_module()
    _, in_doc, _ = module.split_doc((REPO_ROOT / "docs" / "driving.md").read_text(encoding="utf-8"))
    assert in_doc == module.table(), (
        "the configuration table in docs/driving.md differs from DrivingConfig: "
        "run python docs/config_table.py --write"
    )


def test_config_table_has_a_row_per_field_with_its_meaning():
    import dataclasses

    from sb3_cv_rl.envs.driving.config import DrivingConfig

    rows = _config_table_module().table().splitlines()[2:]
    names = [row.split("|")[1].strip().strip("`") for row in rows]
    assert names == [field.name for field in dataclasses.fields(DrivingConfig)]
    for row in rows:
        assert row.split("|")[4].strip(), f"no meaning for {row}: add a comment on the field's line in config.py"


@pytest.mark.parametrize("doc", DOCS, ids=lambda path: str(path.relative_to(REPO_ROOT)))
def test_relative_links_point_at_existing_files(doc):
    broken = []
    for link in _links(doc):
        if re.match(r"^[a-z][a-z0-9+.-]*:", link, flags=re.I):  # http:, https:, mailto:
            continue
        target, _, anchor = link.partition("#")
        path = (doc.parent / target).resolve() if target else doc
        if not path.exists():
            broken.append(f"{link} (no file {path.relative_to(REPO_ROOT) if path.is_relative_to(REPO_ROOT) else path})")
        elif anchor and path.suffix == ".md" and anchor not in _anchors(path):
            broken.append(f"{link} (no heading #{anchor} in {path.relative_to(REPO_ROOT)})")
    assert not broken, f"broken links in {doc.relative_to(REPO_ROOT)}: {broken}"


def test_the_link_checker_sees_links():
    assert len(_links(REPO_ROOT / "README.md")) >= 10
    assert "docs/driving.md" in _links(REPO_ROOT / "README.md")
