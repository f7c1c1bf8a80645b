"""Markdown pages generated from the code: the CLI reference, the API reference and the gallery.

Plain functions returning Markdown text, so the hooks stay thin and a test
can check the pages without running MkDocs.
"""

from __future__ import annotations

import argparse
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from precompute.cli.app import build_parser

#: The heading of the gallery section of pictures that reproduce a thesis figure (they are placed there first).
THESIS_SECTION = "Thesis figures reproduced"
#: Gallery sections after it: file-name pattern → heading, in page order (first match wins).
GALLERY_SECTIONS = (
    ("*-preview.png", "Fabric presets (Cycles previews of a 3 × 3 patch)"),
    ("garment-*.png", "Garments (EEVEE and Cycles)"),
    ("*-relaxed.png", "Parametric vs relaxed yarns"),
    ("*-contact.png", "Contact sheets of bundles"),
    ("*.png", "Figures"),
)
#: The captions file in ``docs/images`` (one table per picture: ``caption``, optional ``thesis``, ``thesis_caption``).
CAPTIONS = "captions.toml"


@dataclass(frozen=True)
class Caption:
    """The caption of one gallery picture.

    Attributes
    ----------
    caption : str
        One line: what the picture shows and how it was made.
    thesis : str
        The thesis figure it reproduces (``"Fig. 8.7"``), or ``""``.
    thesis_caption : str
        The thesis's caption of that figure, shortened (``""`` without ``thesis``).
    """

    caption: str
    thesis: str = ""
    thesis_caption: str = ""


def captions(images: Path) -> dict:
    """The captions of ``images/captions.toml``: picture file name → :class:`Caption`.

    Parameters
    ----------
    images : Path
        The folder of the pictures and of their captions file (``docs/images``).

    Returns
    -------
    dict
        File name (``str``) → :class:`Caption`; empty when there is no captions file.

    Raises
    ------
    ValueError
        An entry that is not a table, lacks a ``caption``, has unknown keys or
        a ``thesis`` without ``thesis_caption``.
    """
    path = Path(images) / CAPTIONS
    if not path.is_file():
        return {}
    out = {}
    for name, entry in tomllib.loads(path.read_text(encoding="utf-8")).items():
        if not isinstance(entry, dict) or not str(entry.get("caption", "")).strip():
            raise ValueError(f"{path.name}: [{name!r}] needs a caption")
        unknown = set(entry) - {"caption", "thesis", "thesis_caption"}
        if unknown:
            raise ValueError(f"{path.name}: [{name!r}] has unknown keys {sorted(unknown)}")
        if bool(entry.get("thesis")) != bool(entry.get("thesis_caption")):
            raise ValueError(f"{path.name}: [{name!r}] needs both thesis and thesis_caption, or neither")
        out[name] = Caption(str(entry["caption"]).strip(), str(entry.get("thesis", "")),
                            str(entry.get("thesis_caption", "")))
    return out


def _subcommands(parser: argparse.ArgumentParser) -> dict:
    """Command name → (its parser, its one-line help); argparse has no public accessor for these."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help or "" for a in action._choices_actions}
            return {name: (sub, helps.get(name, "")) for name, sub in action.choices.items()}
    return {}


def _option_rows(parser: argparse.ArgumentParser) -> list:
    rows = []
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        names = ", ".join(f"`{s}`" for s in action.option_strings) or f"`{action.dest}`"
        if action.metavar and action.option_strings:
            names += f" `{action.metavar if isinstance(action.metavar, str) else ' '.join(action.metavar)}`"
        default = action.default
        shown = "" if default in (None, False, argparse.SUPPRESS) or action.option_strings == [] else f"`{default}`"
        text = (action.help or "").replace("%(default)s", str(default)).replace("%%", "%")
        text = text.replace("|", "\\|").replace("\n", " ")
        rows.append(f"| {names} | {shown} | {text} |")
    return rows


def cli_reference() -> str:
    """The reference of ``python -m precompute``: usage and options of every command.

    Returns
    -------
    str
        Markdown, one section per command in ``--help`` order.
    """
    parser = build_parser()
    out = ["# Command line reference", "",
           "Generated from the argument parser of `python -m precompute` when the site is built.",
           "Every command prints one line `error: …` and exits 2 on a user error, 130 when cancelled.", ""]
    for name, (sub, summary) in _subcommands(parser).items():
        out += [f"## `{name}`", "", (sub.description or summary).strip(), "",
                "```text", sub.format_usage().strip(), "```", "",
                "| option | default | meaning |", "|---|---|---|", *_option_rows(sub), ""]
    return "\n".join(out)


def _modules(package: Path, root: Path) -> list:
    mods = []
    for path in sorted(package.rglob("*.py")):
        if "__pycache__" in path.parts or path.name == "__main__.py":
            continue
        rel = path.relative_to(root.parent).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        mods.append(".".join(parts))
    return mods


def api_pages(root: Path) -> dict:
    """One API page per backend package: every module's public names from its docstrings.

    Parameters
    ----------
    root : Path
        The ``precompute`` package directory.

    Returns
    -------
    dict
        ``"reference/api/<package>.md"`` → Markdown with one mkdocstrings block per module.
    """
    pages = {}
    for package in sorted(p for p in root.iterdir() if (p / "__init__.py").is_file()):
        lines = [f"# `precompute.{package.name}`", ""]
        for mod in _modules(package, root):
            lines += [f"::: {mod}", "    options:", "      show_submodules: false", "      heading_level: 2", ""]
        pages[f"reference/api/{package.name}.md"] = "\n".join(lines)
    return pages


def gallery(images: Path) -> str:
    """The gallery page: every picture under ``images`` with its caption (``captions.toml``).

    Pictures that reproduce a thesis figure come first, under
    :data:`THESIS_SECTION`, with a table of picture → thesis figure; the others
    are grouped by :data:`GALLERY_SECTIONS`. A picture without a caption is
    shown with its file name (``tests/precompute/test_docs_site.py`` fails on it).
    Each caption line links the pages of ``docs/`` that show the picture.

    Parameters
    ----------
    images : Path
        ``docs/images``.

    Returns
    -------
    str
        Markdown linking each picture (relative to ``docs/``), each followed by its caption line.
    """
    images = Path(images)
    notes = captions(images)
    pictures = sorted(images.glob("*.png"))
    used = _pages_using(images)
    out = ["# Gallery", "",
           "Every picture of the documentation, made by the commands its caption names;",
           "`.venv/bin/python tools/gallery_pictures.py` regenerates the preset previews and the garment pair.", ""]
    thesis = sorted((p for p in pictures if p.name in notes and notes[p.name].thesis),
                    key=lambda p: (_figure_number(notes[p.name].thesis), p.name))
    if thesis:
        out += [f"## {THESIS_SECTION}", "", "| picture | thesis | the thesis's figure |", "|---|---|---|"]
        out += [f"| `{p.name}` | {notes[p.name].thesis} | {notes[p.name].thesis_caption} |" for p in thesis]
        out.append("")
        for p in thesis:
            out += _figure(p, notes, used, f"Thesis {notes[p.name].thesis}: ")
    placed = {p.name for p in thesis}
    for pattern, heading in GALLERY_SECTIONS:
        group = [p for p in sorted(images.glob(pattern)) if p.name not in placed]
        if not group:
            continue
        out += [f"## {heading}", ""]
        for p in group:
            placed.add(p.name)
            out += _figure(p, notes, used)
    return "\n".join(out)


def _figure_number(reference: str) -> tuple:
    """``"Figs. 9.10 and 10.14"`` → (9, 10): the first chapter.number of a thesis reference, for ordering."""
    match = re.search(r"(\d+)\.(\d+)", reference)
    return (int(match.group(1)), int(match.group(2))) if match else (999, 0)


def _pages_using(images: Path) -> dict:
    """Picture file name → [(page file name, page title)] of the pages in ``images``' parent that show it."""
    used = {}
    for page in sorted(images.parent.glob("*.md")):
        text = page.read_text(encoding="utf-8")
        title = next((line[2:].strip() for line in text.splitlines() if line.startswith("# ")), page.stem)
        for name in sorted(set(re.findall(r"\(images/([^)\s#]+\.png)", text))):
            used.setdefault(name, []).append((page.name, title))
    return used


def _figure(picture: Path, notes: dict, used: dict, prefix: str = "") -> list:
    """Markdown lines of one picture and its caption line, naming the pages that show it."""
    note = notes.get(picture.name)
    text = note.caption if note else picture.stem
    pages = ", ".join(f"[{title}]({page})" for page, title in used.get(picture.name, []))
    return [f"![{picture.stem}](images/{picture.name})", "", f"*{prefix}{text}*" + (f" — in {pages}" if pages else ""),
            ""]
