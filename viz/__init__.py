"""Meshcat animations and the thesis's figures for solved trajectories.

Everything here takes a :class:`ocp.result.Result`, never solver internals; meshcat is imported
only when an animation is asked for. Every file is written whole or not at all
(:func:`ocp.storage.write_atomic`), and the outputs of a failed solve say so.
"""

from __future__ import annotations

from pathlib import Path


def failure_mark(result) -> str:
    """``"FAILED (<Ipopt status>)"`` for a Result that did not succeed, else ``""``: figures and
    the animation of a failed solve must not pass for a result."""
    return "" if result.success else f"FAILED ({result.failure})"


def write_outputs(result, directory: str | Path) -> list[Path]:
    """Every figure (PNG) and the offline animation (``animation.html``) of a Result."""
    from viz.animation import export_html
    from viz.figures import write_all

    paths = write_all(result, directory)
    paths.append(export_html(result, Path(directory) / "animation.html"))
    return paths
