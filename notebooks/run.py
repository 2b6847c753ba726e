"""Execute the notebooks: in full and write their outputs back, or shrunk (GETUP_QUICK=1) without.

    python notebooks/run.py              # full run, outputs saved into the .ipynb files
    python notebooks/run.py --quick      # what CI does: every notebook, small problems, nothing written
    python notebooks/run.py 03_reference_results.ipynb
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient

HERE = Path(__file__).resolve().parent
NOTEBOOKS = sorted(HERE.glob("[0-9][0-9]_*.ipynb"))


def execute(path: Path, quick: bool, timeout: int = 1800) -> nbformat.NotebookNode:
    """Run every cell of ``path`` in a fresh kernel; raises on the first failing cell."""
    book = nbformat.read(path, as_version=4)
    os.environ["GETUP_QUICK"] = "1" if quick else "0"  # the kernel inherits this environment
    NotebookClient(book, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": str(HERE)}}).execute()
    return book


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("names", nargs="*", help="notebooks to run (default: all)")
    parser.add_argument("--quick", action="store_true", help="shrunk problems, outputs not written")
    args = parser.parse_args()
    paths = [HERE / n for n in args.names] if args.names else NOTEBOOKS
    for k, path in enumerate(paths, 1):
        t0 = time.perf_counter()
        print(f"[{k}/{len(paths)}] {path.name} ...", flush=True)
        book = execute(path, args.quick)
        if not args.quick:
            nbformat.write(book, path)
        print(f"    done in {time.perf_counter() - t0:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
