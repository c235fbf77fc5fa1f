"""Fitness transforms applied between evaluation and selection."""
