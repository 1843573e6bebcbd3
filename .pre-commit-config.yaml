# pre-commit hooks mirroring `make lint`. ruff runs from its pinned hook repo;
# mypy runs from the project's venv (.venv, made by `make`), so it sees the
# installed pydrake stubs and the same mypy settings as CI (pyproject.toml).
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.7
    hooks:
      - id: ruff-check
        files: ^(oac_drake|tests|examples)/
      - id: ruff-format
        files: ^(oac_drake|tests|examples)/
  - repo: local
    hooks:
      - id: mypy
        name: mypy
        entry: .venv/bin/mypy
        language: system
        types: [python]
        files: ^oac_drake/
        # mypy checks the whole package (pyproject.toml: packages), not the
        # staged files alone, so cross-module errors are not missed.
        pass_filenames: false
