# Local hooks: they run the tools of the project's virtualenv (`make venv`, then
# `.venv/bin/pre-commit install`; commit with `.venv/bin` on PATH), so the versions are
# those of constraints.txt and no hook is downloaded.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format
        entry: ruff format --force-exclude
        language: system
        types: [python]
      - id: import-linter
        name: import-linter (layers contract in pyproject.toml)
        entry: lint-imports
        language: system
        pass_filenames: false
        types: [python]
