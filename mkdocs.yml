# The documentation site: `pip install -e '.[docs]'`, then `mkdocs serve` to read it locally and
# `mkdocs build --strict` to check it (CI builds it after the tests, .ci/run).
site_name: azacc
site_description: >-
  A differentiable JAX model of the accuracy of radar bias estimation: where, and how well, the
  biases of a network of surveillance radars can be estimated.
docs_dir: docs
# With --strict these fail the build: links to missing pages or anchors, pages left out of the nav.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
# docs/hooks.py is the build's own code, not a page to publish.
exclude_docs: |
  hooks.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - navigation.footer
    - toc.follow
    - content.code.copy
  palette:
    - media: "(prefers-color-scheme: light)"
      scheme: default
      toggle: {icon: material/weather-night, name: Dark mode}
    - media: "(prefers-color-scheme: dark)"
      scheme: slate
      toggle: {icon: material/weather-sunny, name: Light mode}

hooks:
  - docs/hooks.py

# `mkdocs serve` rebuilds when the library (docstrings, the parser), a notebook or the benchmark
# tables change; a changed notebook is executed again by the hook.
watch:
  - azacc
  - notebooks
  - benchmarks/README.md

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences
  # Pages include repository files (benchmarks/README.md) with --8<--; a missing file fails the build.
  - pymdownx.snippets:
      base_path: !relative $config_dir
      check_paths: true

plugins:
  - search
  - mkdocs-jupyter:
      # The notebooks executed by tests/test_notebooks.py (or by the hook): rendered, not re-run.
      include: ["gallery/*.ipynb"]
      execute: false
      include_source: true
      # The nav's short titles, not the notebooks' long first headings.
      ignore_h1_titles: true
      # No conversion cache (.cache/ in the working directory): converting five notebooks takes
      # about a second.
      cache: false
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            # The docstrings use bold "**Arguments:**" / "**Returns:**" headings over Markdown
            # lists (equinox style), not Google or NumPy sections: render them as Markdown.
            docstring_style: null
            extensions:
              - docs/hooks.py:EscapeLoneStars
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            show_source: false
            show_bases: true
            merge_init_into_class: true
            members_order: source
            filters: ["!^_"]
            separate_signature: true
            show_signature_annotations: false
            heading_level: 2

nav:
  - Getting started: index.md
  - The model: model.md
  - How-to guides:
      - guides/index.md
      - Site a radar: guides/site-a-radar.md
      - Plan a calibration campaign: guides/calibration-campaign.md
      - Estimate biases from a recording: guides/estimate-biases.md
      - Register a network from an archive: guides/archive.md
      - Map a national network: guides/national-network.md
      - Use several devices or hosts: guides/several-devices.md
  - Reference:
      - Scenario files: scenario-files.md
      - Units, conventions, numerics: conventions.md
      - Command line: cli.md
      - API:
          - api/index.md
          - Scene: api/scene.md
          - Covariance and criteria: api/criteria.md
          - Grids and maps: api/grids.md
          - Design: api/design.md
          - Simulation and estimation: api/estimation.md
          - Campaigns: api/campaign.md
          - Registration model: api/registration.md
          - Scenarios and geodesy: api/scenarios.md
          - I/O and interop: api/io.md
          - Plotting: api/plotting.md
  - Gallery:
      - gallery/index.md
      - "01 The paper's Fig. 2": gallery/01_paper_figure.ipynb
      - "02 Siting a fifth radar": gallery/02_siting.ipynb
      - "03 Do estimators reach J?": gallery/03_validation.ipynb
      - "04 Real geography": gallery/04_real_geography.ipynb
      - "05 Registration": gallery/05_registration.ipynb
      - "06 A calibration campaign": gallery/06_campaign.ipynb
  - Performance: performance.md
  - Developing azacc: developing.md
  - Changelog: changelog.md
