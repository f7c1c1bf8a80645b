"""The documentation: every link of README.md and docs/ resolves, and the site builds strictly.

The link check is plain Python (it runs on every interpreter of ``make test``);
the site build needs MkDocs, which only the 3.13 development venv installs.
"""

import os
import re
import subprocess
import sys
import unicodedata
from pathlib import Path

import pytest

from precompute.cli.app import COMMANDS

REPO = Path(__file__).resolve().parents[2]
DOCS = REPO / "docs"
PAGES = [REPO / "README.md", *sorted(DOCS.glob("*.md"))]
#: Pages the site's hooks generate at build time (tools/docs_site/hooks.py): links to them are fine.
GENERATED = {DOCS / "gallery.md", DOCS / "reference" / "cli.md",
             *(DOCS / "reference" / "api" / f"{p.name}.md" for p in (REPO / "precompute").iterdir()
               if (p / "__init__.py").is_file())}

LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"^```.*?^```", re.S | re.M)


def _slug(heading: str) -> str:
    """The anchor MkDocs' toc extension gives a heading: ASCII only, punctuation dropped, runs of spaces and
    dashes → one '-', lower case (Python-Markdown's ``slugify``)."""
    text = unicodedata.normalize("NFKD", re.sub(r"[`*]", "", heading)).encode("ascii", "ignore").decode("ascii")
    text = re.sub(r"[^\w\s-]", "", text).strip().lower()
    return re.sub(r"[-\s]+", "-", text)


def _anchors(page: Path) -> set:
    body = FENCE.sub("", page.read_text(encoding="utf-8"))
    return {_slug(m.group(1)) for m in re.finditer(r"^#+\s+(.*)$", body, re.M)}


def _links(page: Path):
    body = FENCE.sub("", page.read_text(encoding="utf-8"))
    body = re.sub(r"`[^`\n]*`", "", body)
    for m in LINK.finditer(body):
        yield m.group(1)


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_relative_link_and_anchor_resolves(page):
    broken = []
    for target in _links(page):
        if re.match(r"^[a-z]+:", target):
            continue  # external (none today; the site check would flag bad ones as unrecognised)
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        if dest in GENERATED:
            continue
        if not dest.exists():
            broken.append(f"{target} (no such file)")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            broken.append(f"{target} (no heading #{anchor})")
    assert not broken, f"{page.name}: " + ", ".join(broken)


def test_slug_matches_the_toc_rules():
    assert _slug("Bundles read") == "bundles-read"
    assert _slug("`svbrdf`: fitted lobes (ch. 8)") == "svbrdf-fitted-lobes-ch-8"


def test_the_cli_reference_lists_every_command():
    pages = pytest.importorskip("tools.docs_site.pages")
    text = pages.cli_reference()
    for name in COMMANDS:
        assert f"## `{name}`" in text
    assert "%%" not in text


def test_the_site_builds_strictly(tmp_path):
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings")
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                       cwd=REPO, capture_output=True, text=True, timeout=600,
                       env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert r.returncode == 0, r.stderr[-3000:]
    assert (tmp_path / "site" / "reference" / "cli" / "index.html").is_file()
    assert (tmp_path / "site" / "gallery" / "index.html").is_file()
    html = (tmp_path / "site" / "reference" / "api" / "presets" / "index.html").read_text(encoding="utf-8")
    assert "precompute.presets" in html
