"""Experiment files: their schema, running them, event detection, result folders and sweeps."""
