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

extra_css:
  - css/equations.css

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
      - Reproducing Fig. 3: tutorials/fig3.py
      - Effective modes from dynamics: tutorials/effective-modes.py
  - How-to guides:
      - how-to/index.md
      - Bring your own packing: how-to/bring-your-own-packing.md
      - Run on a Dask cluster: how-to/dask-cluster.md
      - Chain stages in Make: how-to/make.md
      - Resume an interrupted run: how-to/resume.md
      - Shard and merge an ensemble: how-to/shard-merge.md
      - Choose the integrator and time step: how-to/integrator.md
  - Concepts:
      - concepts/index.md
      - δ_c, break and form: concepts/deltac.md
      - The second-order onset: concepts/second-order.md
      - A_k^k and the matched step: concepts/harmonicity.md
      - Conventions for λ and β: concepts/conventions.md
      - Effective modes: concepts/effective-modes.md
  - User guide:
      - guide/index.md
      - Commands and exit codes: guide/commands.md
      - Scenes: guide/scenes.md
      - How the stages work: guide/pipeline.md
      - Effective modes from the dynamics: guide/effective.md
      - Stores: guide/stores.md
  - Reference:
      - reference/index.md
      - Command line: reference/cli.md
      - Configuration keys: reference/config.md
      - Store arrays: reference/stores.md
      - Python API: reference/api.md
  - Results:
      - results/index.md
      - Reproduction of the paper: reproduction.md
      - δ_c scaling: deltac_scaling.md
      - Accuracy and cost: results/accuracy-and-cost.md
      - Known limits: results/known-limits.md
      - Benchmarks: benchmarks.md
  - Development: development.md
