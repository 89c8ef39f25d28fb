"""Scenario files: TOML data for `quad3dof run` (see scenarios/README.md)."""
