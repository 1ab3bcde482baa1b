# pre-commit hooks: the same checks as .ci/run, with the project's venv tools (pip install -e '.[test]').
# Install once with `pre-commit install`; run by hand with `pre-commit run --all-files`.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff (F, B, UP, ARG; config in pyproject.toml)
        entry: .venv/bin/ruff check
        language: system
        types: [python]
        files: ^(core|backends|plugins|tests|bench)/
      - id: mypy
        name: mypy (config in pyproject.toml)
        entry: .venv/bin/mypy
        language: system
        types: [python]
        pass_filenames: false  # mypy checks the files listed in [tool.mypy], as .ci/run does
