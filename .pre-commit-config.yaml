# `pre-commit install` once; then ruff runs on every commit with the settings in pyproject.toml
# (the test suite runs the same check: tests/test_lint.py).
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.7
    hooks:
      - id: ruff
