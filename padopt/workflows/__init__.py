"""Workflows: jobs that run the physics layers and write their results through padopt.io (the top layer
below the CLI)."""
