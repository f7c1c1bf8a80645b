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


# -- the gallery (issue 15): every preset's preview, every picture captioned -----------------------------------

IMAGES = DOCS / "images"
PRESETS = sorted(p.stem for p in (REPO / "presets").glob("*.toml"))


def _png_size(path: Path) -> tuple:
    """(width, height) from a PNG's IHDR chunk."""
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR", f"{path.name} is not a PNG"
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


def test_every_shipped_preset_has_a_preview_picture():
    missing = [name for name in PRESETS if not (IMAGES / f"{name}-preview.png").is_file()]
    assert not missing, ("no docs/images/NAME-preview.png for " + ", ".join(missing)
                         + ": run .venv/bin/python tools/gallery_pictures.py --only previews")
    sizes = {name: _png_size(IMAGES / f"{name}-preview.png") for name in PRESETS}
    assert {s for s in sizes.values()} == {(256, 256)}, sizes  # all made as tools/gallery_pictures.py makes them


def test_every_gallery_picture_has_a_caption_and_every_caption_a_picture():
    pages = pytest.importorskip("tools.docs_site.pages")
    notes = pages.captions(IMAGES)
    pictures = {p.name for p in IMAGES.glob("*.png")}
    assert not sorted(pictures - set(notes)), f"pictures without a caption in docs/images/{pages.CAPTIONS}"
    assert not sorted(set(notes) - pictures), f"captions of no picture in docs/images/{pages.CAPTIONS}"


def test_the_gallery_shows_every_picture_once_with_its_caption():
    pages = pytest.importorskip("tools.docs_site.pages")
    notes = pages.captions(IMAGES)
    text = pages.gallery(IMAGES)
    for p in IMAGES.glob("*.png"):
        assert text.count(f"](images/{p.name})") == 1, p.name
        assert notes[p.name].caption in text
    thesis = text.split(f"## {pages.THESIS_SECTION}", 1)[1].split("\n## ", 1)[0]
    reproduced = {name for name, note in notes.items() if note.thesis}
    assert len(reproduced) >= 6  # Figs. 6.14, 6.17, 7.9, 8.6, 8.7, 10.11 at least
    for name in reproduced:
        assert f"| `{name}` | {notes[name].thesis} |" in thesis and f"](images/{name})" in thesis
    for name in set(notes) - reproduced:
        assert name not in thesis
    # every preview sits in the presets section, ordered by figure number in the thesis section
    presets_part = text.split("## Fabric presets", 1)[1].split("\n## ", 1)[0]
    assert all(f"](images/{n}-preview.png)" in presets_part for n in PRESETS)
    numbers = [pages._figure_number(notes[n].thesis) for n in re.findall(r"\| `([^`]+)` \|", thesis)]
    assert numbers == sorted(numbers)
    # each caption line links the pages that show the picture (and only those)
    line = next(x for x in text.splitlines() if x.startswith("*Thesis Fig. 8.7"))
    assert re.search(r"— in \[[^\]]+\]\(garment-guide\.md\)$", line), line
    line = next(x for x in text.splitlines() if x.startswith("*jersey-wool:"))
    assert "(index.md)" in line and "(user-guide.md)" in line and "(method.md)" not in line


def test_a_picture_without_a_caption_falls_back_to_its_name(tmp_path):
    pages = pytest.importorskip("tools.docs_site.pages")
    (tmp_path / "a-preview.png").write_bytes(b"")
    (tmp_path / "b.png").write_bytes(b"")
    (tmp_path / pages.CAPTIONS).write_text('["b.png"]\ncaption = "the b picture"\nthesis = "Fig. 3.4"\n'
                                           'thesis_caption = "plain knit and purl"\n', encoding="utf-8")
    text = pages.gallery(tmp_path)
    assert "*a-preview*" in text and "*Thesis Fig. 3.4: the b picture*" in text
    assert "| `b.png` | Fig. 3.4 | plain knit and purl |" in text


@pytest.mark.parametrize("body, message", [
    ('["x.png"]\nthesis = "Fig. 1.1"\n', "needs a caption"),
    ('["x.png"]\ncaption = "x"\nthesis = "Fig. 1.1"\n', "both thesis and thesis_caption"),
    ('["x.png"]\ncaption = "x"\ncredit = "me"\n', "unknown keys"),
    ('caption = "no table"\n', "needs a caption"),
])
def test_malformed_captions_are_refused(tmp_path, body, message):
    pages = pytest.importorskip("tools.docs_site.pages")
    (tmp_path / pages.CAPTIONS).write_text(body, encoding="utf-8")
    with pytest.raises(ValueError, match=message):
        pages.captions(tmp_path)


def test_gallery_pictures_keeps_existing_pictures_and_refuses_unknown_presets(monkeypatch, capsys):
    tool = pytest.importorskip("tools.gallery_pictures")
    assert tool.shipped_presets() == PRESETS

    def no_subprocess(*args, **kwargs):
        raise AssertionError(f"nothing should run: {args}")

    monkeypatch.setattr(tool.subprocess, "run", no_subprocess)
    assert tool.main([]) == 0  # every picture exists: nothing is rendered without --force
    assert "0 picture(s) written" in capsys.readouterr().out
    assert tool.main(["no-such-preset"]) == 2
    assert "no shipped preset no-such-preset" in capsys.readouterr().err

    def failing(cmd, **kwargs):
        raise tool.subprocess.CalledProcessError(2, cmd)

    monkeypatch.setattr(tool.subprocess, "run", failing)
    assert tool.main(["--force", "--only", "previews", "vgroove"]) == 2  # one line, no traceback
    assert capsys.readouterr().err.startswith("error: -m precompute preview")


def test_gallery_pictures_composes_cells_with_white_gaps():
    np = pytest.importorskip("numpy")
    tool = pytest.importorskip("tools.gallery_pictures")
    cells = [[np.full((3, 2, 4), v, np.float32) for v in (0.1, 0.2)], [np.full((3, 2, 4), v, np.float32)
                                                                      for v in (0.3, 0.4)]]
    grid = tool.compose(cells)
    g = tool._GAP
    assert grid.shape == (6 + g, 4 + g, 3)
    assert np.all(grid[:3, :2] == np.float32(0.1)) and np.all(grid[:3, 2 + g:] == np.float32(0.2))
    assert np.all(grid[3 + g:, :2] == np.float32(0.3)) and np.all(grid[3 + g:, 2 + g:] == np.float32(0.4))
    assert np.all(grid[3:3 + g] == 1.0) and np.all(grid[:, 2:2 + g] == 1.0)


def test_the_garment_pair_is_there_as_the_tool_makes_it():
    tool = pytest.importorskip("tools.gallery_pictures")
    side = 2 * tool.CELL + tool._GAP  # 2 × 2 cells: heightfield and BTF rows, EEVEE and Cycles columns
    assert _png_size(IMAGES / tool.GARMENT_PNG) == (side, side)
    assert "images/" + tool.GARMENT_PNG in (DOCS / "garment-guide.md").read_text(encoding="utf-8")
