"""MkDocs hooks of the documentation site: pages generated from the code at build time.

``mkdocs.yml`` names this file under ``hooks:``.  Pages added to the site
without being written into ``docs/``:

* ``reference/cli.md`` — every ``python -m precompute`` command, from the
  argument parser itself (:func:`precompute.cli.app.build_parser`), so the
  reference cannot drift from the code;
* ``reference/api/<package>.md`` — one page per backend package, each module
  rendered from its numpydoc docstrings by mkdocstrings;
* ``gallery.md`` — every picture in ``docs/images/`` with its caption from
  ``docs/images/captions.toml``: the thesis-figure reproductions first, then by kind.

They are appended to the navigation of ``mkdocs.yml`` under *Gallery* and
*Reference*.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

from mkdocs.structure.files import File

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from tools.docs_site.pages import api_pages, cli_reference, gallery  # noqa: E402

_API = api_pages(REPO / "precompute")


class _DocstringStyleAsInfo(logging.Filter):
    """Report griffe's docstring-layout remarks as information, not warnings.

    Strict mode is there for broken links, missing pages and bad references;
    a continuation line indented by two spaces instead of four is a matter
    for review, not a reason to fail the build.
    """

    def filter(self, record):
        if record.levelno == logging.WARNING and "docstring" in record.getMessage():
            record.levelno, record.levelname = logging.INFO, "INFO"
        return True


def on_startup(command, dirty):
    """Install the docstring-remark filter on griffe's logger."""
    for name in ("griffe", "mkdocs.plugins.griffe", "mkdocs.plugins.mkdocstrings_handlers.python"):
        logging.getLogger(name).addFilter(_DocstringStyleAsInfo())


def on_config(config):
    """Append the generated pages to the navigation."""
    nav = list(config["nav"] or [])
    api = [{uri.rsplit("/", 1)[1][:-3]: uri} for uri in sorted(_API)]
    nav += [{"Gallery": "gallery.md"},
            {"Reference": [{"Command line": "reference/cli.md"}, {"Python API": api}]}]
    config["nav"] = nav
    return config


def on_files(files, config):
    """Add the generated pages to the site's files."""
    pages = {"reference/cli.md": cli_reference(), "gallery.md": gallery(Path(config["docs_dir"]) / "images")}
    pages.update(_API)
    for uri, text in pages.items():
        files.append(File.generated(config, uri, content=text))
    return files
