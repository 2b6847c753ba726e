"""Strategies that solve a Problem several times: a coarse grid first, mesh refinement, and the
one-call ``solve`` that picks them."""

from ocp.strategies.one_call import solve

__all__ = ["solve"]
