site_name: pomdp-plan-bench
site_description: Benchmarks, datasets and reference agents for long-memory, long-horizon planning in POMDPs (POMDiffuser suite).
repo_url: https://github.com/pomdp-plan-bench/pomdp-plan-bench
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    - scheme: default
      primary: indigo

# docs/scripts holds the figure script and the hooks, not pages; docs/notes the dated run notes
# (the history of results), kept out of the site.
exclude_docs: |
  scripts/
  notes/

hooks:
  - docs/scripts/hooks.py

validation:
  nav:
    omitted_files: info  # pages outside the nav (e.g. a helper's new page) are listed, not fatal
    not_found: warn
  links:
    not_found: warn
    anchors: warn

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            heading_level: 2
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true

markdown_extensions:
  - admonition
  - tables
  - attr_list
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tasks:
      - MemoryMaze2D: envs/maze.md
      - Superimposed MNIST: envs/smnist.md
      - Blind Color Matching: envs/bcm.md
  - Datasets: datasets.md
  - Scoring: scoring.md
  - Agent protocol: agent_protocol.md
  - Architecture: architecture.md
  - Use with…: use-with.md
  - Leaderboard: leaderboard.md
  - Baselines: baselines.md
  - Training at scale: training-at-scale.md
  - Results: results.md
  - Play and render: play.md
  - Performance: performance.md
  - API reference: api.md
  - Versions: versions.md
  - Changelog: changelog.md
