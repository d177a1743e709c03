"""What Loopcheck requires of an FMU and of the variables a config maps onto it: one rule,
in one place, for ``validate`` (:func:`assessment.config.loading.model_issues`), the web form (which
validates with it) and the run (:meth:`assessment.fmi.fmu.FmuSystem.check_variables`).

Reads model descriptions only (:class:`assessment.fmi.fmu_description.ModelInfo`); never loads a binary.
"""

from __future__ import annotations

import difflib
import re
from pathlib import Path
from typing import TYPE_CHECKING

from assessment.errors import ConfigIssue, FmuError

if TYPE_CHECKING:
    from assessment.fmi.fmu_description import ModelInfo, VariableInfo

FLOAT_TYPES = ("Real", "Float64")
_INPUT_POINTER = re.compile(r"^/system/(u|r|inputs/.+)$|^/doe/disturbances/\d+/variable$")


def settable(v: VariableInfo) -> bool:
    """Whether the master may set ``v`` between steps: an input, or a tunable parameter."""
    return v.causality == "input" or (v.causality == "parameter" and v.variability == "tunable")


#: The types of the loop's signals y, u, r, z: floats and integers (FMI 3 Float32 and Int*,
#: FMI 2 Integer), exchanged as doubles.
NUMERIC_TYPES = (*FLOAT_TYPES, "Float32", "Integer") + tuple(
    f"{s}Int{n}" for s in ("", "U") for n in (8, 16, 32, 64)
)
#: The types Loopcheck can hold constant (system.inputs) and switch by an input function
#: (a disturbance): numbers and Booleans (0 false, anything else true).
HELD_TYPES = (*NUMERIC_TYPES, "Enumeration", "Boolean")

#: What the variable mapped at each kind of config field must be, as a phrase; the one rule
#: for validate (``assessment.config.loading.model_issues``) and run (:meth:`FmuSystem.check_variables`).
ROLE_RULES = {
    "measured": "a numeric (float or integer) output, or a local numeric variable",
    "driven": "a numeric (float or integer) input, or a tunable numeric parameter",
    "switched": "an input (or a tunable parameter) of type float, integer or Boolean",
    "held": "an input (or a tunable parameter) of type float, integer or Boolean",
    "recorded": "a numeric (float or integer) variable",
    "parameter": "a parameter",
}


def loop_units(info: ModelInfo, *, y: str, u: str, u_scale: float = 1.0) -> dict[str, str]:
    """The units of the loop's signals from the model description: {"y", "u", "kp"}.

    y: the unit of the FMU's y (declared on it or its type; "1" when it has none). u: the
    controller's output; it is percent unless the FMU input takes u as it comes (u_scale 1)
    in a unit of its own, and a fraction ("1") taken from percent (u_scale 0.01) is percent
    too. kp: [u]/[y].
    """
    y_var, u_var = info.variable(y), info.variable(u)
    y_unit = (y_var.unit if y_var is not None else None) or "1"
    fmu_u = u_var.unit if u_var is not None else None
    u_unit = fmu_u if u_scale == 1 and fmu_u and fmu_u != "1" else "%"
    return {"y": y_unit, "u": u_unit, "kp": f"{u_unit}/{y_unit}" if y_unit != "1" else u_unit}


def role_of(pointer: str) -> str:
    """The role (a key of ROLE_RULES) of the config field at ``pointer``."""
    if pointer == "/system/y":
        return "measured"
    if pointer.startswith("/system/inputs/"):
        return "held"
    if pointer.startswith("/system/outputs/"):
        return "recorded"
    if pointer.startswith("/system/parameters/"):
        return "parameter"
    if pointer.startswith("/doe/disturbances/"):
        return "switched"
    if pointer.startswith("/suggestion/holdout/inputs/"):
        return "driven"  # the holdout varies them over a numeric range
    if _INPUT_POINTER.match(pointer):
        return "driven"
    return "recorded"


def fits_role(v: VariableInfo, role: str) -> bool:
    """Whether variable ``v`` can serve in ``role`` (see ROLE_RULES)."""
    numeric = v.type in NUMERIC_TYPES
    if role == "measured":
        return numeric and v.causality in ("output", "local")
    if role == "driven":
        return numeric and settable(v)
    if role in ("held", "switched"):
        return settable(v) and v.type in HELD_TYPES
    if role == "parameter":
        return v.causality in ("parameter", "structuralParameter")
    return numeric


def role_issue(info: ModelInfo, pointer: str, name: str) -> ConfigIssue | None:
    """Why ``name`` cannot be mapped at ``pointer`` (None if it can): an unknown name with its
    close matches, or a variable of the wrong kind with the ones that would do."""
    v = info.variable(name)
    if v is None:
        return unknown_variables(info, [(pointer, name)]).issues[0]
    role = role_of(pointer)
    if fits_role(v, role):
        return None
    fitting = [x.name for x in info.variables if fits_role(x, role) and x.causality != "local"]
    shown = ", ".join(fitting[:8]) + (f" (+{len(fitting) - 8} more)" if len(fitting) > 8 else "")
    hint = ""
    if role == "parameter" and settable(v):
        hint = "; an input is held constant under system.inputs, not system.parameters"
    elif role == "driven" and v.type in HELD_TYPES and settable(v):
        hint = "; an input of this type can be held constant under system.inputs"
    return ConfigIssue(
        pointer,
        f"'{name}' is a {v.variability} {v.causality} of type {v.type} in "
        f"{Path(info.path).name}, not {ROLE_RULES[role]}{hint}; candidates: {shown or 'none'}",
    )


def unknown_variables(info: ModelInfo, pairs: list[tuple[str, str]]) -> FmuError:
    """An FmuError (fmu_variable_unknown) for names (pointer, name) the FMU lacks, each issue
    with its close matches."""
    names = [v.name for v in info.variables]
    issues = []
    for pointer, name in pairs:
        close = difflib.get_close_matches(name, names, n=3, cutoff=0.6)
        if not close:
            lowered = {n.lower(): n for n in names}
            close = [lowered[c] for c in difflib.get_close_matches(name.lower(), lowered, n=3)]
        hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        issues.append(
            ConfigIssue(pointer, f"'{name}' is not a variable of {Path(info.path).name}{hint}")
        )
    err = FmuError(
        "; ".join((f"{i.pointer}: " if i.pointer else "") + i.message for i in issues),
        code="fmu_variable_unknown",
        pointer=issues[0].pointer or None,
    )
    err.issues = issues
    return err


def interface_of(info: ModelInfo, fmi_type: str) -> str:
    """The interface ("cs" or "me") that ``fmi_type`` ("auto", "cs", "me") picks."""
    if fmi_type == "auto":
        return "cs" if info.supports_cs else "me"
    return fmi_type


def interface_issue(info: ModelInfo, fmi_type: str) -> str | None:
    """Why the FMU cannot run as ``fmi_type``, with the remedy; None if it can."""
    name = Path(info.path).name
    if not (info.supports_cs or info.supports_me):
        return f"{name} declares neither co-simulation nor model exchange"
    kind = interface_of(info, fmi_type)
    if kind == "cs" and not info.supports_cs:
        return f"{name} does not support co-simulation; set system.fmi_type to 'me' or 'auto'"
    if kind == "me" and not info.supports_me:
        return f"{name} does not support model exchange; set system.fmi_type to 'cs' or 'auto'"
    return None
