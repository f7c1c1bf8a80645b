"""Markdown pages generated from the code: the CLI reference, the API reference and the gallery.

Plain functions returning Markdown text, so the hooks stay thin and a test
can check the pages without running MkDocs.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from precompute.cli.app import build_parser

#: Gallery sections: file-name pattern → heading, in page order (first match wins).
GALLERY_SECTIONS = (
    ("*-preview.png", "Fabric presets (Cycles previews of a 3 × 3 patch)"),
    ("*-vs-*.png", "Comparisons"),
    ("garment-*.png", "Garments"),
    ("*-contact.png", "Contact sheets of bundles"),
    ("*.png", "Figures"),
)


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
    """The gallery page: every picture under ``images``, grouped by :data:`GALLERY_SECTIONS`.

    Parameters
    ----------
    images : Path
        ``docs/images``.

    Returns
    -------
    str
        Markdown linking each picture (relative to ``docs/``), with its file name as caption.
    """
    placed, out = set(), ["# Gallery", "", "Every picture of the documentation, made by the commands the pages name.", ""]
    for pattern, heading in GALLERY_SECTIONS:
        group = [p for p in sorted(images.glob(pattern)) if p.name not in placed]
        if not group:
            continue
        out += [f"## {heading}", ""]
        for p in group:
            placed.add(p.name)
            out += [f"![{p.stem}](images/{p.name})", "", f"*{p.stem}*", ""]
    return "\n".join(out)
