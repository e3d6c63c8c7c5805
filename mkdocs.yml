# The documentation site: `pip install -e '.[docs]'`, then `mkdocs serve` (live) or
# `mkdocs build --strict` (what CI runs: any warning, a broken link or anchor included, fails).
# docs/reference/cli.md and docs/reference/schema.md are generated: `python docs/generate.py`.
site_name: graphsparse
site_description: Learning-guided sparsification of RRT exploration graphs, the reference tool
docs_dir: docs
# Scripts beside the pages (generate.py, results/sync_figures.py) are not part of the site.
exclude_docs: |
  *.py

theme:
  name: material
  font: false  # no web fonts: the site builds and reads offline
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy

# Every link and anchor problem is a warning, so `mkdocs build --strict` fails on it.
validation:
  omitted_files: warn
  not_found: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 3
            members_order: source
            show_signature_annotations: true
            merge_init_into_class: true

markdown_extensions:
  - admonition
  - tables
  - attr_list
  - pymdownx.details
  - pymdownx.superfences
  - toc:
      permalink: true
  # Pages include committed files, e.g. --8<-- "results/report/table1.md"; a missing one fails.
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

nav:
  - Home: index.md
  - Guides:
      - Reproduce Table I: guides/reproduce-table1.md
      - Train a pruner: guides/train.md
      - Search a rule with evolution strategies: guides/evolve.md
      - Write a new pruner: guides/new-pruner.md
      - Gymnasium environment: guides/gym.md
      - Run on a Ray cluster: guides/ray.md
  - Reference:
      - Command line: reference/cli.md
      - Rules: rules.md
      - Results schema: reference/schema.md
      - Python API: reference/api.md
  - Results:
      - Table I: results/table1.md
      - Checkpoints: results/checkpoints.md
      - The fair protocol: results/fair.md
      - The tips pruners: results/tips.md
      - Rule ablation: results/ablation.md
      - Performance: results/performance.md
      - Findings: findings.md
  - Development: development.md
