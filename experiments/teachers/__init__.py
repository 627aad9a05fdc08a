"""Diagnostics of the labelling teachers."""
