# `pip install -e ".[lint]" && pre-commit install`: ruff (lint and format) and mypy on every commit, as CI runs them
# (.ci/run's lint steps). The hooks run the versions installed in this environment (language: system),
# the ones pinned in pyproject.toml's extras, so a hook and CI never disagree.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types: [python]
        require_serial: true
      - id: ruff-format
        name: ruff format
        entry: ruff format --force-exclude
        language: system
        types: [python]
        require_serial: true
      - id: mypy
        name: mypy (the files and settings of [tool.mypy] in pyproject.toml)
        entry: mypy
        language: system
        types: [python]
        pass_filenames: false
        require_serial: true
