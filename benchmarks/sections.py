"""BENCHMARKS.md is made of sections, each written by one script; a script rewrites only its own."""

from __future__ import annotations

import os
import platform
import re
from pathlib import Path

import casadi as ca

BENCHMARKS = Path(__file__).resolve().parents[1] / "BENCHMARKS.md"
HEADER = "# Benchmarks\n\nEach section below is written by the script it names; run it again to refresh it.\n"


def machine() -> str:
    cpu = "unknown CPU"
    try:
        cpu = next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return (f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
            f"Python {platform.python_version()}, casadi {ca.__version__} (Ipopt with MUMPS)")


def write_section(name: str, text: str, path: Path = BENCHMARKS) -> Path:
    """Replace the section ``name`` of ``path`` (between its markers), or append it."""
    begin, end = f"<!-- section {name} -->", f"<!-- end {name} -->"
    block = f"{begin}\n{text.strip()}\n{end}\n"
    old = path.read_text() if path.exists() else HEADER
    pattern = re.compile(re.escape(begin) + ".*?" + re.escape(end) + "\n?", re.S)
    new = pattern.sub(lambda _: block, old) if pattern.search(old) else old.rstrip() + "\n\n" + block
    path.write_text(new)
    return path
