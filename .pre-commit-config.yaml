# The suite's two linters before each commit, from the project's own environment (the test extra
# installs both): `pip install pre-commit && pre-commit install` once. The same checks run in the
# test suite (tests/unit/test_lint.py), so in .ci/run.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check (rule set in pyproject.toml)
        entry: ruff check --force-exclude
        language: system
        types: [python]
      - id: mypy
        name: mypy (strict on control/, plant/, base/)
        entry: mypy
        language: system
        types: [python]
        pass_filenames: false
