# The docs site: `make docs` builds it into site/ (strict), `make docs-serve` serves it live.
# The reference pages (CLI, config keys, store arrays) are generated at build time by the hook
# jamcli/docgen.py from the code itself; the tutorials are jupytext notebooks (plain Python,
# docs/tutorials/*.py) that mkdocs-jupyter executes on every build, so one that stops working
# fails the build.
site_name: jamcli
site_description: Vibrational physics of jammed disk packings from the command line
docs_dir: docs
site_dir: site
strict: true
# the old reports are linked from results/index.md until they are restructured into it
not_in_nav: |
  /benchmarks.md
  /reproduction.md
  /deltac_scaling.md
exclude_docs: |
  /data/
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  font: false            # no web fonts fetched: the site reads offline
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
  palette:
    scheme: default

hooks:
  - jamcli/docgen.py

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - mkdocs-jupyter:
      include: ["tutorials/*.py"]
      execute: true
      allow_errors: false
      cache: false         # run on every build: a tutorial that stops working fails it
      include_source: true
  - mkdocstrings:
      handlers:
        python:
          options:
            show_root_heading: true
            show_source: false
            members_order: source
            docstring_style: sphinx

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - tutorials/index.md
      - Your first ensemble study: tutorials/first-ensemble.py
  - How-to guides:
      - how-to/index.md
      - Bring your own packing: how-to/bring-your-own-packing.md
  - Concepts: concepts/index.md
  - Reference:
      - reference/index.md
      - Command line: reference/cli.md
      - Configuration keys: reference/config.md
      - Store arrays: reference/stores.md
      - Python API: reference/api.md
  - Results: results/index.md
