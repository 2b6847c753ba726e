"""``getup tasks``: the built-in tasks, then how to write a task file."""

from __future__ import annotations

import argparse


def add_parser(sub) -> None:
    tasks = sub.add_parser("tasks", help="list the built-in tasks and the keys of a task file")
    tasks.set_defaults(run=run)


def _weight(value) -> str:
    return f"({', '.join(f'{x:g}' for x in value)})" if isinstance(value, tuple) else f"{value:g}"


def run(args: argparse.Namespace) -> int:
    import robot
    from ocp import task_file
    from ocp.humanoid import BENCHMARKS

    for name, (start, goal, contacts, w) in BENCHMARKS.items():
        # Under the cost terms' names, which solve(weights=...) and `getup sweep --grid` take.
        weights = ", ".join(f"{term} {_weight(value)}" for term, value in w.as_mapping().items())
        print(f"{name:<20s} {start} -> {goal}; contacts {', '.join(contacts)}; weights {weights}")
    print()
    print(f"Any planar robot: a .toml task file in place of TASK (getup solve, sweep, mpc), e.g. "
          f"{robot.EXAMPLES / 'acrobot.toml'}. Its keys:")
    for line in task_file.describe():
        print(line)
    return 0
