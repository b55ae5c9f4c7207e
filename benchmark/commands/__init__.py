"""Subcommands of ``python -m benchmark`` (one module each; see benchmark/cli.py)."""
