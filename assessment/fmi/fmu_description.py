"""What an FMU's modelDescription.xml says, read from the zip without loading a binary (the
web process reads it on upload): :func:`describe_model` gives a :class:`ModelInfo`.

Bad input raises :class:`~assessment.errors.FmuError` naming the file and the cause, with a
stable code: fmu_not_found, fmu_not_zip, fmu_no_model_description,
fmu_model_description_invalid, fmu_unsupported. A model description that fails strict
validation but can be read gives an :class:`FmuWarning`, not a crash.
"""

from __future__ import annotations

import os
import re
import warnings
import zipfile
from dataclasses import asdict, dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import fmpy
from fmpy.model_description import ValidationError, read_model_description

from assessment.config.requirements import FLOAT_TYPES
from assessment.errors import FmuError


class FmuWarning(UserWarning):
    """A quirk of an FMU that Loopcheck works around (the message says what and how)."""


@dataclass(frozen=True)
class VariableInfo:
    """One model variable as the model description declares it (start as written there)."""

    name: str
    value_reference: int
    causality: str
    variability: str
    type: str
    unit: str | None = None
    start: str | None = None
    description: str | None = None
    min: str | None = None  # the declared range, as written (the variable's, else its type's)
    max: str | None = None

    @property
    def is_float(self) -> bool:
        return self.type in FLOAT_TYPES

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class DefaultExperiment:
    """The model description's default experiment (s; None where not given)."""

    start_time: float | None = None
    stop_time: float | None = None
    tolerance: float | None = None
    step_size: float | None = None


@dataclass(frozen=True)
class ModelInfo:
    """What modelDescription.xml says about an FMU (no binary loaded to learn it).

    ``platforms`` are the folders under binaries/ that hold files (e.g. "linux64",
    "x86_64-linux"), ``warnings`` what strict validation found.
    """

    path: str
    fmi_version: str
    model_name: str
    guid: str
    description: str | None
    generation_tool: str | None
    supports_cs: bool
    supports_me: bool
    model_identifier_cs: str | None
    model_identifier_me: str | None
    can_get_and_set_state_cs: bool
    can_get_and_set_state_me: bool
    default_experiment: DefaultExperiment
    variables: tuple[VariableInfo, ...]
    platforms: tuple[str, ...]
    has_sources: bool
    warnings: tuple[str, ...] = ()
    log_categories: tuple[str, ...] = ()

    @property
    def inputs(self) -> list[VariableInfo]:
        return [v for v in self.variables if v.causality == "input"]

    @property
    def outputs(self) -> list[VariableInfo]:
        return [v for v in self.variables if v.causality == "output"]

    @property
    def parameters(self) -> list[VariableInfo]:
        return [v for v in self.variables if v.causality in ("parameter", "structuralParameter")]

    @cached_property
    def _by_name(self) -> dict[str, VariableInfo]:
        return {v.name: v for v in self.variables}

    def variable(self, name: str) -> VariableInfo | None:
        """The variable called ``name``, or None."""
        return self._by_name.get(name)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["variables"] = [v.to_dict() for v in self.variables]
        d["inputs"] = [v.name for v in self.inputs]
        d["outputs"] = [v.name for v in self.outputs]
        d["parameters"] = [v.name for v in self.parameters]
        d["platforms"] = list(self.platforms)
        d["warnings"] = list(self.warnings)
        d["log_categories"] = list(self.log_categories)
        return d


def _float_or_none(value: Any) -> float | None:
    try:
        return None if value is None else float(value)
    except (TypeError, ValueError):
        return None


def open_archive(path: Path) -> zipfile.ZipFile:
    """The FMU's zip archive, open; FmuError for a missing file, a folder, a file that is not
    a zip, and an archive without modelDescription.xml."""
    if not path.exists():
        raise FmuError(f"{path}: FMU file not found", code="fmu_not_found")
    if not path.is_file():
        raise FmuError(f"{path}: is a folder, not an FMU file", code="fmu_not_zip")
    if not zipfile.is_zipfile(path):
        raise FmuError(
            f"{path.name}: not an FMU (an FMU is a zip archive, this file is not one)",
            code="fmu_not_zip",
        )
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise FmuError(
            f"{path.name}: cannot open the zip archive ({exc})", code="fmu_not_zip"
        ) from exc
    if "modelDescription.xml" not in zf.namelist():
        zf.close()
        raise FmuError(
            f"{path.name}: no modelDescription.xml at the top of the archive, so this is not "
            "an FMU",
            code="fmu_no_model_description",
        )
    return zf


def _read(path: Path) -> tuple[Any, list[str]]:
    """fmpy's model description and what strict validation found (empty when it passes)."""
    try:
        return read_model_description(str(path), validate=True), []
    except ValidationError as exc:
        problems = [str(p) for p in exc.problems]
    except Exception as exc:  # noqa: BLE001 - fmpy raises bare Exception for XML and version errors
        problems = [str(exc)]
    try:
        return read_model_description(str(path), validate=False), problems
    except Exception as exc:  # noqa: BLE001
        if "Unsupported FMI version" in str(exc):
            raise FmuError(
                f"{path.name}: {exc}; Loopcheck runs FMI 2.0 and 3.0", code="fmu_unsupported"
            ) from exc
        raise FmuError(
            f"{path.name}: modelDescription.xml cannot be read ({exc})",
            code="fmu_model_description_invalid",
        ) from exc


def _strict_notes(name: str, problems: list[str]) -> list[str]:
    if not problems:
        return []
    shown = "; ".join(problems[:5]) + (f" (+{len(problems) - 5} more)" if len(problems) > 5 else "")
    return [f"{name}: the model description fails strict validation but is used anyway: {shown}"]


def _platforms(names: list[str]) -> tuple[str, ...]:
    """The folders under binaries/ that hold files."""
    return tuple(
        sorted(
            {
                n.split("/")[1]
                for n in names
                if n.startswith("binaries/") and n.count("/") >= 2 and not n.endswith("/")
            }
        )
    )


def _variables(md: Any) -> tuple[VariableInfo, ...]:
    return tuple(
        VariableInfo(
            name=v.name,
            value_reference=int(v.valueReference),
            causality=v.causality or "local",
            variability=v.variability or "continuous",
            type=v.type,
            unit=v.unit or getattr(v.declaredType, "unit", None),
            start=None if v.start is None else str(v.start),
            description=v.description,
            min=v.min if v.min is not None else getattr(v.declaredType, "min", None),
            max=v.max if v.max is not None else getattr(v.declaredType, "max", None),
        )
        for v in md.modelVariables
    )


def _default_experiment(md: Any) -> DefaultExperiment:
    de = md.defaultExperiment
    return DefaultExperiment(
        start_time=_float_or_none(de and de.startTime),
        stop_time=_float_or_none(de and de.stopTime),
        tolerance=_float_or_none(de and de.tolerance),
        step_size=_float_or_none(de and de.stepSize),
    )


def describe_model(path: str | os.PathLike) -> ModelInfo:
    """Read an FMU's modelDescription.xml (never loads its binary).

    A model description that fails strict (schema) validation but can be read gives an
    FmuWarning and the problems in ``ModelInfo.warnings``. Raises FmuError for a missing file,
    a file that is not a zip, no or unreadable model description, FMI 1.0.
    """
    path = Path(path)
    with open_archive(path) as zf:
        names = zf.namelist()
    md, problems = _read(path)
    if md.fmiVersion == "1.0":
        raise FmuError(
            f"{path.name}: FMI 1.0 is not supported; Loopcheck runs FMI 2.0 and 3.0",
            code="fmu_unsupported",
        )
    notes = _strict_notes(path.name, problems)
    cs, me = md.coSimulation, md.modelExchange
    info = ModelInfo(
        path=str(path),
        fmi_version=md.fmiVersion,
        model_name=md.modelName,
        guid=md.guid,
        description=md.description,
        generation_tool=md.generationTool,
        supports_cs=cs is not None,
        supports_me=me is not None,
        model_identifier_cs=cs.modelIdentifier if cs else None,
        model_identifier_me=me.modelIdentifier if me else None,
        can_get_and_set_state_cs=bool(cs and cs.canGetAndSetFMUstate),
        can_get_and_set_state_me=bool(me and me.canGetAndSetFMUstate),
        default_experiment=_default_experiment(md),
        variables=_variables(md),
        platforms=_platforms(names),
        has_sources=any(n.startswith("sources/") and n.endswith(".c") for n in names),
        warnings=tuple(notes),
        log_categories=tuple(c.name for c in md.logCategories),
    )
    for note in notes:
        warnings.warn(note, FmuWarning, stacklevel=2)
    return info


def platform_folder(fmi_version: str) -> str:
    """The binaries/ folder of this machine for an FMU of ``fmi_version`` (FMI 3 names it by
    the platform tuple, FMI 2 by its own names)."""
    return fmpy.platform_tuple if fmi_version.startswith("3") else fmpy.platform


def binary_issue(info: ModelInfo) -> str | None:
    """Why the FMU has no binary for this machine (from the archive's listing), or None."""
    folder = platform_folder(info.fmi_version)
    if folder in info.platforms:
        return None
    name = Path(info.path).name
    others = ", ".join(info.platforms) or "none"
    hint = (
        "; it carries C sources only, which Loopcheck does not build"
        if info.has_sources and not info.platforms
        else "; export it again with a binary for this platform"
    )
    return (
        f"{name} has no binary for this platform (binaries/{folder}/; binaries in the FMU: "
        f"{others}){hint}"
    )


#: Log categories that carry the FMU's warnings and errors (the FMI standard's logStatus*,
#: and tools' own names for them); call traces and event logs are left off: they would log
#: every call of every step.
_REASON_CATEGORY = re.compile(r"status|error|warning|fatal|discard|assert|singular|nonlinear", re.I)


#: A category of a numbered series (logLevel1 .. logLevel6 of some Modelica tools).
_NUMBERED_CATEGORY = re.compile(r"^(\D*?)(\d+)$")
#: How many of the lowest levels of a numbered series are switched on: errors and warnings.
NUMBERED_LEVELS_ON = 2


def debug_categories(info: ModelInfo) -> list[str]:
    """The declared log categories Loopcheck switches on (fmi2SetDebugLogging): those that
    tell why a model fails, by name, and of a series of numbered categories (logLevel1 ..
    logLevelN, at least two) the lowest :data:`NUMBERED_LEVELS_ON` levels, which such tools
    give their errors and warnings. Empty when the FMU declares none (logging then stays
    off, and the FMU logs its errors without being asked, as the standard requires)."""
    names = list(info.log_categories)
    on = [c for c in names if _REASON_CATEGORY.search(c)]
    series: dict[str, list[tuple[int, str]]] = {}
    for c in names:
        m = _NUMBERED_CATEGORY.match(c)
        if m:
            series.setdefault(m.group(1), []).append((int(m.group(2)), c))
    for levels in series.values():
        if len(levels) >= 2:
            on += [c for _, c in sorted(levels)[:NUMBERED_LEVELS_ON] if c not in on]
    return on
