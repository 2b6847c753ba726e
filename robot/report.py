"""Backend comparison and graph sizes: the dynamics report printed by ``getup report``."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from robot.model import INTERFACE, Model


def random_states(model: Model, count: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """``count`` random arguments per interface input, each of shape (count, nq).

    q is uniform within the joint bounds; v, a and tau are normal with scales 2 rad/s,
    5 rad/s^2 and 50 N m, wide enough to exercise every velocity-product term.
    """
    n = model.nq
    return {
        "q": rng.uniform(model.q_lower, model.q_upper, size=(count, n)),
        "v": rng.normal(0.0, 2.0, size=(count, n)),
        "a": rng.normal(0.0, 5.0, size=(count, n)),
        "tau": rng.normal(0.0, 50.0, size=(count, n)),
    }


def evaluate(f: ca.Function, states: dict[str, np.ndarray]) -> np.ndarray:
    """``f`` at every state, stacked: shape (count, *output shape)."""
    count = next(iter(states.values())).shape[0]
    mapped = f.map(count)
    args = [states[name].T for name in f.name_in()]
    out = np.array(mapped(*args))
    rows, cols = f.size_out(0)
    return out.reshape(rows, count, cols, order="F").transpose(1, 0, 2)


def backend_differences(a: Model, b: Model, states: dict[str, np.ndarray]) -> dict[str, float]:
    """Largest absolute difference between two models' Functions over ``states``, by name."""
    fa, fb = a.functions(), b.functions()
    return {name: float(np.max(np.abs(evaluate(fa[name], states) - evaluate(fb[name], states)))) for name in fa}


GRAPH_FUNCTIONS = ("inverse_dynamics", "mass_matrix", "bias", "forward_dynamics")


def graph_sizes(model: Model) -> dict[str, tuple[int, int]]:
    """(nodes, instructions) of the model's casadi SX graphs for the dynamics Functions."""
    return {name: (getattr(model, name).n_nodes(), getattr(model, name).n_instructions()) for name in GRAPH_FUNCTIONS}


def tree_size(f: ca.Function) -> int:
    """Nodes of ``f``'s outputs written as expression trees, every shared subexpression repeated.

    casadi's SX graph stores each subexpression once (``n_nodes``); a computer-algebra system
    that prints or simplifies expressions works on the trees, whose size this counts.
    """
    size = {}  # work-vector slot -> tree size of the value it holds now
    total = 0
    for k in range(f.n_instructions()):
        op, inputs, outputs = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        if op in (ca.OP_INPUT, ca.OP_CONST, ca.OP_PARAMETER):
            size[outputs[0]] = 1
        elif op == ca.OP_OUTPUT:
            total += size[inputs[0]]
        else:
            size[outputs[0]] = 1 + sum(size[i] for i in inputs if i >= 0)
    return total


def dynamics_report(states: int = 100, seed: int = 0) -> str:
    """Text report: largest backend difference per Function, graph sizes, postures."""
    import robot
    from robot import postures

    if states < 1:
        raise ValueError(f"--states must be at least 1, got {states}")
    cf, pn = robot.humanoid("closed_form"), robot.humanoid("pinocchio")
    diffs = backend_differences(cf, pn, random_states(cf, states, np.random.default_rng(seed)))
    lines = [f"Closed form vs Pinocchio at {states} random states (seed {seed}): largest |difference|"]
    lines += [f"  {name:<22s} {value:9.2e}" for name, value in diffs.items()]
    lines.append(f"  {'all':<22s} {max(diffs.values()):9.2e}")
    lines.append("")
    lines.append("casadi SX graph sizes (nodes / instructions)")
    lines.append(f"  {'function':<18s} {'closed form':>20s} {'Pinocchio':>20s}")
    size_cf, size_pn = graph_sizes(cf), graph_sizes(pn)
    labels = {"inverse_dynamics": "RNEA", "mass_matrix": "CRBA", "bias": "RNEA a=0",
              "forward_dynamics": "ABA"}
    for name in GRAPH_FUNCTIONS:
        (n1, i1), (n2, i2) = size_cf[name], size_pn[name]
        lines.append(f"  {name:<18s} {n1:>9d} / {i1:<8d}  {n2:>9d} / {i2:<8d} ({labels[name]})")
    lines.append("  (closed-form forward dynamics: a symbolic solve of B a = tau - h; "
                 "the thesis reports 8.2 thousand nodes for its final model)")
    lines.append("")
    lines.append("Postures: nearest feasible q_1 shift (thesis: prone -0.69 deg, supine +0.42 deg)")
    for name in postures.POSTURES:
        q0 = postures.nominal(name)
        _, shift = postures.nearest_feasible(cf, q0, postures.CONTACTS[name])
        lines.append(f"  {name:<9s} q = {np.degrees(q0).round(2)} deg, shift {math.degrees(shift):+.3f} deg")
    return "\n".join(lines)


__all__ = ["INTERFACE", "backend_differences", "dynamics_report", "evaluate", "graph_sizes", "random_states"]
