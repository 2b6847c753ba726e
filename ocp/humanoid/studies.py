"""The thesis's numerical studies (Chapter 5) as functions, with its own figures to compare.

Used by ``benchmarks/formulations.py`` and the notebooks: each study solves real problems and
returns plain rows; :func:`markdown_table` lays them out beside the thesis's numbers.
"""

from __future__ import annotations

import statistics
from dataclasses import replace

from ocp.humanoid import BENCHMARKS, foot_of, humanoid_task
from ocp.inputs import Boundary, Values
from ocp.problem import Problem
from ocp.strategies import solve

COLUMNS = [("embedded", "D"), ("embedded", "PS+D"), ("augmented", "D"), ("augmented", "PS+D")]

# Table 5.4: (iterations, seconds) per task and column; PS+D entries as (PS, D) pairs.
THESIS_54 = {
    "prone_to_standing": {("embedded", "D"): (200, 311), ("embedded", "PS+D"): ((383, 37), (337, 49)),
                          ("augmented", "D"): (181, 707), ("augmented", "PS+D"): ((291, 32), (442, 113))},
    "standing_to_prone": {("embedded", "D"): (317, 648), ("embedded", "PS+D"): ((703, 20), (440, 27)),
                          ("augmented", "D"): (193, 827), ("augmented", "PS+D"): ((209, 16), (308, 51))},
    "supine_to_standing": {("embedded", "D"): (953, 1408), ("embedded", "PS+D"): ((1114, 19), (592, 26)),
                           ("augmented", "D"): (346, 1170), ("augmented", "PS+D"): ((265, 21), (311, 66))},
    "standing_to_supine": {("embedded", "D"): (86, 128), ("embedded", "PS+D"): ((258, 25), (174, 36)),
                           ("augmented", "D"): (91, 257), ("augmented", "PS+D"): ((250, 19), (240, 65))},
}
# Table 5.5, supine -> standing: M1 minimal, M2 all, M3 guard.
THESIS_55 = {
    "minimal": THESIS_54["supine_to_standing"],
    "all": {("embedded", "D"): (676, 1120), ("embedded", "PS+D"): ((1372, 19), (1315, 27)),
            ("augmented", "D"): (355, 2363), ("augmented", "PS+D"): ((247, 21), (357, 132))},
    "guard": {("embedded", "D"): (239, 283), ("embedded", "PS+D"): ((1214, 19), (468, 21)),
              ("augmented", "D"): (379, 775), ("augmented", "PS+D"): ((234, 21), (363, 35))},
}
# Tables 5.1 and 5.2, supine -> standing, PS+D, augmented: value -> ((PS, D) iterations, (PS, D) s);
# None is the thesis's "loc. infeasibility".
THESIS_51 = {2e4: ((145, 22), (176, 84)), 3e4: ((313, 21), (315, 73)), 5e4: ((265, 21), (311, 66)),
             7e4: ((442, 24), (425, 73)), 1e5: ((2015, 184), (1549, 589))}
THESIS_52 = {2e-2: None, 3e-2: ((527, 35), (603, 117)), 5e-2: ((265, 21), (311, 66)),
             7e-2: ((212, 20), (216, 59)), 1e-1: ((279, 19), (254, 58))}
# Section 5.4 (supine -> standing, D, augmented, minimal): kept weight -> (iterations, seconds).
THESIS_54_COST = {"u": (245, 946), "qd": (199, 694), "qdd": (246, 883), "hand": (316, 1272)}


def timed(task, repeats: int = 1, **options):
    """Solve ``repeats`` times; the last Result and the median wall time of each Ipopt phase."""
    return repeat(lambda: solve(task, **options), repeats)


def repeat(run, repeats: int = 1):
    """Call ``run() -> Result`` ``repeats`` times; the last Result and each phase's median time."""
    times, result = [], None
    for _ in range(repeats):
        result = run()
        times.append([p.wall_time for p in result.phases])
    return result, [statistics.median(t[k] for t in times) for k in range(len(times[0]))]


def formulations(task, model, inactive: str = "minimal", repeats: int = 1, progress=None) -> dict:
    """The four columns of Table 5.4 for one task: {(contacts, mode): (Result, median times)}."""
    row = {}
    for contacts, mode in COLUMNS:
        row[(contacts, mode)] = timed(task, repeats, model=model, contacts=contacts, inactive=inactive,
                                      pseudo_static=(mode == "PS+D"))
        if progress:
            progress(f"{task.name} {inactive} {contacts} {mode}: {row[(contacts, mode)][0].summary()}")
    return row


def cell(result, medians) -> tuple[str, str]:
    """'iterations' and 'time' entries in the thesis's format, e.g. '286 (=265+21)'."""
    its = [p.iterations for p in result.phases]
    flag = "" if result.success else f" FAILED ({result.status})"
    if len(its) == 1:
        return f"{its[0]}{flag}", f"{medians[0]:.2f}"
    return f"{sum(its)} (={its[0]}+{its[1]}){flag}", f"{sum(medians):.2f} (={medians[0]:.2f}+{medians[1]:.2f})"


def thesis_cell(entry) -> tuple[str, str]:
    its, secs = entry
    if isinstance(its, tuple):
        return f"{sum(its)} (={its[0]}+{its[1]})", f"{sum(secs)} (={secs[0]}+{secs[1]})"
    return str(its), str(secs)


def markdown_table(title: str, rows: dict, thesis: dict, label: str) -> str:
    """Our iterations and times beside the thesis's, one block of four lines per row."""
    lines = [f"### {title}", "", f"| {label} | | " + " | ".join(f"{c} {m}" for c, m in COLUMNS) + " |",
             "| --- | --- |" + " --- |" * len(COLUMNS)]
    for name, cells in rows.items():
        ours = [cell(*cells[col]) for col in COLUMNS]
        theirs = [thesis_cell(thesis[name][col]) for col in COLUMNS]
        lines.append(f"| {name} | iterations | " + " | ".join(o[0] for o in ours) + " |")
        lines.append("| | thesis | " + " | ".join(t[0] for t in theirs) + " |")
        lines.append("| | time (s) | " + " | ".join(o[1] for o in ours) + " |")
        lines.append("| | thesis (s) | " + " | ".join(t[1] for t in theirs) + " |")
    return "\n".join(lines) + "\n"


def hand_penetration(result) -> float:
    """Deepest the hands go into the ground, m."""
    k = result.point_names.index("hand")
    return float(max(0.0, -result.points[:, 1, k].min()))


def contact_sweep(task, model, parameter: str, values, repeats: int = 1) -> list[dict]:
    """Tables 5.1 and 5.2: PS+D, augmented, with one contact parameter changed.

    One Problem is built and solved for every value; a benchmark task's start and goal are
    searched again with the swept contact parameters (the postures that can be held still
    depend on them), any other task keeps its own.
    """
    problem = Problem(task, model)
    rows = []
    for value in values:
        contact = replace(task.contact, **{parameter: float(value)})
        ends = {}
        if task.name in BENCHMARKS:
            swept = humanoid_task(task.name, model=model, contact=contact, foot=foot_of(task))
            ends = {"start": swept.start, "goal": swept.goal}
        result, medians = repeat(lambda: problem.solve(Values(contact=contact), Boundary(**ends)), repeats)
        rows.append({"value": float(value), "result": result, "iterations": [p.iterations for p in result.phases],
                     "times": medians, "penetration": hand_penetration(result), "success": result.success,
                     "start": ends.get("start", task.start), "goal": ends.get("goal", task.goal)})
    return rows


#: The thesis's names of its weights (Section 5.4), by cost term.
WEIGHT_KEYS = {"L_u": "u", "L_qd": "qd", "L_qdd": "qdd", "L_yH": "hand"}


def single_cost_terms(task, model, factor: float = 1e-3) -> dict:
    """Section 5.4: each weight kept, the others multiplied by ``factor``; D, augmented, minimal.

    Returns {kept weight ("u", "qd", "qdd", "hand", or the term's name): Result}; one Problem
    serves every variant.
    """
    problem = Problem(task, model)
    scaled = {name: tuple(factor * x for x in w) if isinstance(w, tuple) else factor * w
              for name, w in task.weights.items()}
    return {WEIGHT_KEYS.get(kept, kept): problem.solve(Values(weights={**scaled, kept: w}), pseudo_static=False)
            for kept, w in task.weights.items()}


__all__ = ["COLUMNS", "THESIS_51", "THESIS_52", "THESIS_54", "THESIS_55", "THESIS_54_COST", "cell",
           "contact_sweep", "formulations", "hand_penetration", "markdown_table", "repeat", "single_cost_terms",
           "thesis_cell", "timed"]
