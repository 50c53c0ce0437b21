# The same checks as .ci/run, before each commit (`pre-commit install` once). Local hooks run the
# venv's own ruff and mypy, so nothing is downloaded and the versions match CI.
repos:
  - repo: local
    hooks:
      - id: ruff-format
        name: ruff format --check
        entry: .venv/bin/ruff format --check
        language: system
        types: [python]
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check
        language: system
        types: [python]
      - id: mypy
        name: mypy (src)
        entry: .venv/bin/mypy
        language: system
        pass_filenames: false
        types: [python]
