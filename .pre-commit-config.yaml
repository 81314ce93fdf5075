# Notebooks are committed executed top to bottom, outputs and execution counts kept (tests/test_notebooks_clean.py
# checks it). nbstripout removes only what changes on every run without meaning anything: widget state
# (metadata.widgets), run timings and other volatile cell metadata; cell ids become 0, 1, 2, ...
# Once per clone: pip install pre-commit && pre-commit install
repos:
  - repo: https://github.com/kynan/nbstripout
    rev: 0.9.2
    hooks:
      - id: nbstripout
        args: ["--keep-count", "--keep-output", "--extra-keys=metadata.widgets"]
