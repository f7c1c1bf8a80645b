# The documentation site: `make docs` builds it into build/site (strict: a broken link or page fails the build).
site_name: Loomlight
site_description: Cloth rendering after Daubert's "Hardware-Supported Cloth Rendering", as a Blender extension and a precompute backend.
docs_dir: docs
site_dir: build/site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
  palette:
    - scheme: default
      primary: indigo
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.arithmatex:
      generic: true
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
hooks:
  - tools/docs_site/hooks.py
nav:
  - Home: index.md
  - Guides:
      - User guide: user-guide.md
      - From a preset to a garment: garment-guide.md
      - Fabric presets: presets.md
      - The Blender extension: extension.md
      - Farm bakes (Dask): farm.md
  - Formats:
      - Bundle format: bundle-format.md
      - Tile files: tile-files.md
  - How it works:
      - Method: method.md
      - Volumetric textures by slicing: slicing.md
      - Architecture: architecture.md
      - Reliability: reliability.md
      - Blender light units: blender-light-units.md
      - Blender facts we measured: blender-facts.md
  - Benchmarks: benchmarks.md
