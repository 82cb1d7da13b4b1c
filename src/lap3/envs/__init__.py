"""Environments for planning: fast vectorised simulations with snapshot/restore."""
