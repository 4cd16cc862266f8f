"""Figures of servo runs (matplotlib, imported on demand)."""
