"""Meshcat animations and the thesis's figures for solved trajectories (see issue 4)."""
