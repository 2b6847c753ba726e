"""Task files: a robot's URDF and an :class:`ocp.Task` written in TOML.

``load("acrobot.toml")`` returns the Task and the robot's :class:`robot.Model` (Pinocchio on the
URDF); ``robot/examples/acrobot.toml`` and ``cartpole.toml`` are examples, ``getup tasks`` lists
the keys (:func:`describe`).

The keys are those of :data:`MODEL_KEYS` (what :func:`robot.load_urdf` takes) and every field
of :class:`ocp.Task` (:data:`TASK_KEYS`); a key left out takes the Task's default. Numbers per
joint come in lists in the URDF's joint order (``q_lower`` and ``q_upper`` finite); a limit
``u_max`` or ``v_max`` of ``inf`` (TOML's bare float, not the string "inf") means none. Tables:

- ``[contact]``: fields of :class:`robot.contact.ContactModel` (F0, kappa, mu, xdot_ref);
- ``[costs]``: each cost term under its name, in the order written. The shorthands
  (:data:`SHORTHANDS`) take the weight alone: ``L_u = [1.0, 1.0]`` is ``Torque(weight=(1, 1))``
  (integral of sum_j W_u,j u_j^2), ``L_qd = 0.1`` is ``Velocity(0.1)`` (W_qd |v|^2), ``L_qdd =
  0.01`` is ``Acceleration(0.01)`` (W_qdd |a|^2). Any term, shorthand or not, is also a table
  of its ``type`` (a class of :mod:`ocp.terms`; a shorthand's name implies it) and its fields:
  ``L_yH = {type = "PointHeight", point = "tip", weight = 1000.0}``;
- ``[constraints]``: each path constraint under its name, a table of its ``type`` (registered
  with :func:`ocp.terms.register`: ``ocp.humanoid`` registers ``FootConstraint``) and its fields.

Every error is one line, a ValueError that starts with the task file's path and names the key.
"""

from __future__ import annotations

from dataclasses import MISSING
from pathlib import Path

import robot
from ocp.formulation import check_task
from ocp.tasks import Task
from ocp.terms import TERM_TYPES, Acceleration, Constraint, Cost, Torque, Velocity, term_from_dict
from robot.checks import vector
from robot.contact import ContactModel

#: Keys that build the model, with what each is.
MODEL_KEYS = {
    "urdf": "the robot's URDF file, relative to the task file",
    "points": "frames whose positions the model exports, any of them a contact point (default: every moving joint)",
    "gravity": "gravity in world coordinates, 3 numbers in m/s^2 (default: the world's -z projected into the plane)",
}
#: Every field of ocp.Task, with what it is in a task file.
TASK_KEYS = {
    "name": "task name (default: the file's name without .toml)",
    "start": "joint positions at t = 0, rad (m for a prismatic joint), reached at rest",
    "goal": "joint positions at t = T, reached at rest",
    "contacts": "points with an active ground contact",
    "costs": "[costs] table: the cost terms by name",
    "constraints": "[constraints] table: the path constraint terms by name (default: none)",
    "contact": "[contact] table: the smooth contact's parameters",
    "N": "intervals",
    "T": "horizon, s",
    "q_lower": "lowest joint positions (default: the URDF's position limits)",
    "q_upper": "highest joint positions (default: the URDF's position limits)",
    "ground": "whether there is a ground at height 0",
    "grid": "node times as fractions of T, N + 1 numbers from 0 to 1 (default: uniform)",
    "u_max": "largest |torque| per joint, N m or N, inf for none (default: the URDF's effort limits)",
    "v_max": "largest |velocity| per joint, rad/s or m/s, inf for none (default: the URDF's velocity limits)",
    "actuated": "names of the joints with a motor (default: the URDF's, those with an effort limit above 0)",
}
REQUIRED = ("urdf", "start", "goal", "costs")
#: Task fields given per joint: a list of nq numbers.
PER_JOINT = ("start", "goal", "q_lower", "q_upper", "u_max", "v_max")
#: Task fields that are lists of names.
NAMES = ("contacts", "actuated")
#: Defaults of a task file where the Task has none.
FILE_DEFAULTS = {"contacts": ()}
#: Cost terms written with their weight alone, by their default names.
SHORTHANDS = {cls.__dataclass_fields__["name"].default: cls for cls in (Torque, Velocity, Acceleration)}


def load(path, backend: str | None = None) -> tuple[Task, robot.Model]:
    """The Task and robot of the task file ``path``.

    Parameters
    ----------
    path
        A ``.toml`` task file (see the module).
    backend
        None or ``"pinocchio"``: a URDF is loaded by the Pinocchio backend only.

    Raises
    ------
    ValueError
        One line naming the file and what is wrong: no such file, bad TOML (with its line), a
        missing or unknown key, a list of the wrong length, a URDF that is not there (the path
        looked for) or that Pinocchio refuses, a value the Task refuses.
    """
    path = Path(path)
    if backend is not None and backend != "pinocchio":
        raise ValueError(f"{path}: a task file's robot is a URDF, which only the pinocchio backend loads, "
                         f"not {backend}")
    data = _read(path)
    model = _model(path, data)
    task = _task(path, data, model)
    try:
        check_task(model, task)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None
    return task, model


def _read(path: Path) -> dict:
    """The TOML of a task file, its keys checked (not their values)."""
    import tomllib  # here: 5 ms to import, and a built-in task reads no file

    try:
        with open(path, "rb") as file:
            data = tomllib.load(file)
    except FileNotFoundError:
        raise ValueError(f"{path}: no such task file") from None
    except IsADirectoryError:
        raise ValueError(f"{path}: is a folder, not a task file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: not valid TOML: {err}") from None
    except OSError as err:
        raise ValueError(f"{path}: cannot read it: {err.strerror}") from None
    known = [*MODEL_KEYS, *TASK_KEYS]
    for key in data:
        if key not in known:
            raise ValueError(f"{path}: unknown key {key!r}; the keys are {', '.join(known)}")
    missing = [key for key in REQUIRED if key not in data]
    if missing:
        raise ValueError(f"{path}: missing key(s) {', '.join(missing)}; a task file needs {', '.join(REQUIRED)}")
    return data


def _model(path: Path, data: dict) -> robot.Model:
    urdf = data["urdf"]
    if not isinstance(urdf, str) or not urdf:
        raise ValueError(f"{path}: urdf must be the path of a URDF file, got {urdf!r}")
    found = path.parent / urdf  # an absolute urdf stays itself
    if not found.is_file():
        raise ValueError(f"{path}: urdf {urdf!r}: no such file {found}")
    points = _names(path, data, "points")
    gravity = data.get("gravity")
    if gravity is not None:
        gravity = _numbers(path, "gravity", gravity, 3)
        try:
            gravity = vector("gravity", gravity)
        except ValueError as err:
            raise ValueError(f"{path}: {err}") from None
    try:
        return robot.load_urdf(found, points=points, gravity=gravity)
    except (ValueError, FileNotFoundError) as err:
        raise ValueError(f"{path}: {err}") from None


def _task(path: Path, data: dict, model: robot.Model) -> Task:
    values = {key: data[key] for key in TASK_KEYS if key in data}
    values = {**FILE_DEFAULTS, "name": path.stem, **values}
    joints = f"one per joint of {model.name}: {', '.join(model.joint_names)}" if model.joint_names else ""
    for key in PER_JOINT:
        if key in values:
            values[key] = tuple(_numbers(path, key, values[key], model.nq, joints))
    for key in NAMES:
        if key in values:
            values[key] = _names(path, values, key)
    if "grid" in values:
        values["grid"] = tuple(_numbers(path, "grid", values["grid"]))
    values["costs"] = _terms(path, values["costs"], "costs", Cost, model)
    values["constraints"] = _terms(path, values.get("constraints", {}), "constraints", Constraint, model)
    if "contact" in values:
        values["contact"] = _contact(path, values["contact"])
    try:
        return Task(**values)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None


def _numbers(path: Path, key: str, value, size: int | None = None, what: str = "") -> list:
    if not isinstance(value, list):
        raise ValueError(f"{path}: {key} must be a list of numbers, got {value!r}")
    if size is not None and len(value) != size:
        raise ValueError(f"{path}: {key} has {len(value)} entries, expected {size}" + (f" ({what})" if what else ""))
    return value  # each number is checked by the Task or robot.load_urdf, which name the entry


def _names(path: Path, data: dict, key: str) -> tuple[str, ...] | None:
    value = data.get(key)
    if value is None:
        return None
    if not isinstance(value, (list, tuple)) or not all(isinstance(name, str) for name in value):
        raise ValueError(f"{path}: {key} must be a list of names, got {value!r}")
    return tuple(value)


def _contact(path: Path, table) -> ContactModel:
    if not isinstance(table, dict):
        raise ValueError(f"{path}: contact must be a table of {', '.join(ContactModel.names())}, got {table!r}")
    for key in table:
        if key not in ContactModel.names():
            raise ValueError(f"{path}: unknown key 'contact.{key}'; the keys of [contact] are "
                             f"{', '.join(ContactModel.names())}")
    try:
        return ContactModel(**table)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None


def term_types(kind: type) -> list[str]:
    """Names of the registered term types of ``kind`` (Cost or Constraint)."""
    return [name for name, cls in TERM_TYPES.items() if issubclass(cls, kind)]


def _terms(path: Path, table, section: str, kind: type, model: robot.Model) -> tuple:
    if not isinstance(table, dict):
        raise ValueError(f"{path}: {section} must be a table of terms by name, got {table!r}")
    types = ", ".join(term_types(kind)) or "none registered"
    terms = []
    for name, value in table.items():
        where = f"{path}: {section}.{name}"
        if not isinstance(value, dict):
            if kind is not Cost or name not in SHORTHANDS:
                alone = f"only {', '.join(SHORTHANDS)} are a weight alone; " if kind is Cost else ""
                raise ValueError(f"{where}: {alone}a term is a table, {name} = {{type = TYPE, FIELD = VALUE, ...}} "
                                 f"with TYPE one of {types}")
            value = {"weight": value}
        value = dict(value)
        if "name" in value:
            raise ValueError(f"{where}: a term's name is its key; drop name = {value['name']!r}")
        kind_name = value.pop("type", SHORTHANDS[name].__name__ if kind is Cost and name in SHORTHANDS else None)
        if kind_name is None:
            raise ValueError(f"{where}: missing type; the types: {types}")
        if kind_name not in term_types(kind):
            raise ValueError(f"{where}: unknown type {kind_name!r}; the types: {types}")
        try:
            term = term_from_dict({"type": kind_name, "name": name, **value})
            term.check(model)  # a weight per joint, a point the model has
        except (ValueError, TypeError) as err:
            raise ValueError(f"{where}: {err}") from None
        terms.append(term)
    return tuple(terms)


def default_of(key: str):
    """What a task file without ``key`` has (MISSING: it is required, or the text says)."""
    if key in FILE_DEFAULTS:
        return FILE_DEFAULTS[key]
    f = Task.__dataclass_fields__.get(key)
    if f is None:
        return MISSING
    return f.default_factory() if f.default_factory is not MISSING else f.default


def _toml(value) -> str | None:
    """A default in TOML's spelling (None: there is nothing to show)."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (int, float)):
        return f"{value:g}"
    if isinstance(value, tuple):
        return "[" + ", ".join(map(repr, value)) + "]"
    if isinstance(value, ContactModel):
        return ", ".join(f"{k} = {v:g}" for k, v in value.values().items())
    return None


def describe() -> list[str]:
    """The syntax, one line per key with its default: what ``getup tasks`` prints."""
    lines = []
    for key, text in {**MODEL_KEYS, **TASK_KEYS}.items():
        default = _toml(default_of(key))
        if key in REQUIRED:
            text += " (required)"
        elif default is not None and "default" not in text:
            text += f" (default {default})"
        lines.append(f"  {key:<11s} {text}")
    shorthands = ", ".join(f"{name} = W ({cls.__name__})" for name, cls in SHORTHANDS.items())
    lines.append(f"  {'':<11s} a cost: {shorthands}, or any term NAME = {{type = TYPE, FIELD = VALUE, ...}}")
    lines.append(f"  {'':<11s} with TYPE one of {', '.join(term_types(Cost))} (ocp.terms); limits: inf for none")
    return lines


__all__ = ["FILE_DEFAULTS", "MODEL_KEYS", "REQUIRED", "SHORTHANDS", "TASK_KEYS", "default_of", "describe", "load",
           "term_types"]
