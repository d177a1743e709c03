"""The variable table of a model (``models/<name>/model.json``) and what is generated from it.

One table gives both the C header ``model_vars.h`` (value references, start values, kinds) and
``modelDescription.xml`` for FMI 2.0 and 3.0, so that the two cannot drift apart.
"""

from __future__ import annotations

import hashlib
import json
import re
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

MODELS_DIR = Path(__file__).resolve().parent
COMMON_DIR = MODELS_DIR / "common"
GENERATION_TOOL = "Loopcheck models 0.1.0"

_CAUSALITIES = {"parameter", "input", "output", "local"}
#: Variable types of the table: the element name in FMI 3.0 (FMI 2.0 writes Float32 as Real and
#: Int32 as Integer) and the character of VAR_TYPE in the generated header.
TYPES = {"Real": "r", "Float32": "f", "Int32": "i", "Boolean": "b"}
#: What a model is in a loop: the controlled system (a plant) or a controller.
KINDS = ("system", "controller")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class Variable:
    """One Real variable of a model.

    ``kind`` is one character: T time, p fixed parameter, t tunable parameter, i input,
    o output, l local, x continuous state, d state derivative.
    """

    name: str
    vr: int
    kind: str
    start: float | None = None
    unit: str | None = None
    description: str = ""
    nominal: float = 1.0
    derivative_of: int | None = None  # vr of the state, for kind "d"
    discrete: bool = False  # a local that changes only at communication points
    dependencies: tuple[str, ...] = ()  # an output's direct inputs; empty: all (undeclared)
    min: float | None = None  # validity range of an input: the FMU refuses values outside it
    max: float | None = None
    type: str = "Real"  # one of TYPES; the glue stores every value as a double

    @property
    def causality(self) -> str:
        return {
            "T": "independent",
            "p": "parameter",
            "t": "parameter",
            "i": "input",
            "o": "output",
        }.get(self.kind, "local")

    @property
    def variability(self) -> str:
        if self.discrete or (self.type in ("Int32", "Boolean") and self.kind in "iol"):
            return "discrete"
        return {"p": "fixed", "t": "tunable"}.get(self.kind, "continuous")

    @property
    def initial(self) -> str | None:
        if self.kind in ("p", "t"):
            return "exact"
        if self.kind in ("o", "l", "x", "d"):
            return "calculated"
        return None

    @property
    def c_name(self) -> str:
        """The C identifier suffix: der(x) -> der_x."""
        return re.sub(r"[^A-Za-z0-9_]", "_", self.name).strip("_").replace("__", "_")


@dataclass(frozen=True)
class ModelSpec:
    """A model as its model.json describes it, with value references assigned in table order.

    ``kind`` is "system" (a plant) or "controller". A ``sampled`` model is discrete-time: no
    continuous states, co-simulation only, its discrete states move once per doStep (the C file
    then implements ``model_sample`` too) and it has no ``solver_step``.
    """

    name: str
    title: str
    description: str
    source: str
    delays: int
    solver_step: float
    default_experiment: dict
    variables: tuple[Variable, ...]
    directory: Path = field(compare=False)
    kind: str = "system"
    sampled: bool = False
    checks_outputs: bool = False  # the C file implements model_check_outputs
    log_categories: tuple[str, ...] = ()  # declared in the model description
    #: The C file implements model_check_derivatives (model exchange may fail to evaluate).
    checks_derivatives: bool = False
    #: The C file implements model_event_update (and model_event_indicators when
    #: event_indicators names locals whose sign changes are state events).
    events: bool = False
    #: Messages go out only while their category is switched on (fmi2SetDebugLogging), errors
    #: too, as some tools' FMUs do; else errors always and the rest with logging on.
    log_filtered: bool = False
    #: The FMU refuses to run past the stop time of its default experiment, as FMUs of some
    #: tools do.
    stops_at_stop_time: bool = False
    event_indicators: tuple[str, ...] = ()

    @property
    def states(self) -> list[Variable]:
        return [v for v in self.variables if v.kind == "x"]

    @property
    def derivatives(self) -> list[Variable]:
        return [v for v in self.variables if v.kind == "d"]

    def variable(self, name: str) -> Variable:
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(name)

    @property
    def source_files(self) -> list[Path]:
        """Every file the build of this model reads (for staleness and the GUID)."""
        own = sorted(p for p in self.directory.iterdir() if p.suffix in (".c", ".h", ".json"))
        common = sorted(p for p in COMMON_DIR.iterdir() if p.suffix in (".c", ".h"))
        tools = [MODELS_DIR / "spec.py", MODELS_DIR / "builder.py"]
        return own + common + tools

    @property
    def guid(self) -> str:
        """Deterministic: changes whenever the table or any C source changes."""
        digest = hashlib.sha256()
        for path in self.source_files:
            if path.suffix in (".c", ".h", ".json"):
                digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
        return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "loopcheck:" + digest.hexdigest())) + "}"


def model_names(kind: str | None = "system") -> list[str]:
    """The bundled models of one kind ("system" or "controller"; None: every kind): the
    folders of models/ with a model.json, sorted."""
    names = sorted(p.parent.name for p in MODELS_DIR.glob("*/model.json"))
    if kind is None:
        return names
    return [n for n in names if _kind_of(MODELS_DIR / n / "model.json") == kind]


def _kind_of(path: Path) -> str:
    return json.loads(path.read_text()).get("kind", "system")


def load_spec(name: str | Path, *, directory: Path | None = None) -> ModelSpec:
    """Read models/<name>/model.json, or <name>/model.json when ``name`` is a folder (a Path),
    or ``directory``/model.json (test models live outside the library). Raises KeyError for an
    unknown model, ValueError for a malformed table."""
    if directory is not None:
        path = Path(directory) / "model.json"
    else:
        path = (name if isinstance(name, Path) else MODELS_DIR / name) / "model.json"
    if not path.is_file():
        raise KeyError(name)
    raw = json.loads(path.read_text())
    kind = raw.get("kind", "system")
    if kind not in KINDS:
        raise ValueError(f"{path}: kind must be one of {', '.join(KINDS)}, not {kind!r}")
    sampled = bool(raw.get("sampled", False))
    variables: list[Variable] = [Variable("time", 0, "T", description="Simulation time")]
    for e in _entries(raw, sampled):
        var = _variable(path, e, vr=len(variables), vkind=_variable_kind(path, e, sampled))
        variables.append(var)
        if var.kind == "x":
            variables.append(_derivative(var, e, vr=len(variables)))
    _check_names(path, variables)
    return ModelSpec(
        name=raw["name"],
        title=raw["title"],
        description=raw["description"],
        source=raw["source"],
        delays=int(raw.get("delays", 0)),
        solver_step=float(raw.get("solver_step", 0.1)),
        default_experiment=dict(raw.get("default_experiment", {})),
        variables=tuple(variables),
        directory=path.parent.resolve(),
        kind=kind,
        sampled=sampled,
        checks_outputs=bool(raw.get("checks_outputs", False)),
        log_categories=tuple(raw.get("log_categories", ())),
        checks_derivatives=bool(raw.get("checks_derivatives", False)),
        events=bool(raw.get("events", False)),
        log_filtered=bool(raw.get("log_filtered", False)),
        stops_at_stop_time=bool(raw.get("stops_at_stop_time", False)),
        event_indicators=tuple(raw.get("event_indicators", ())),
    )


def _entries(raw: dict, sampled: bool) -> list[dict]:
    """The table's variables, with the parameter solver_step of a continuous model."""
    entries = list(raw["variables"])
    if not sampled and not any(e["name"] == "solver_step" for e in entries):
        entries.append(
            {
                "name": "solver_step",
                "causality": "parameter",
                "start": float(raw.get("solver_step", 0.1)),
                "unit": "s",
                "description": "Largest internal RK4 step of co-simulation (the communication "
                "step is split into equal substeps no longer than this)",
            }
        )
    return entries


_KIND_OF_CAUSALITY = {"input": "i", "output": "o"}


def _variable_kind(path: Path, e: dict, sampled: bool) -> str:
    """The kind letter of table entry ``e`` (p, t, i, o, x, l), its rules checked."""
    name = e["name"]
    if not _NAME.match(name) or name in ("time",):
        raise ValueError(f"{path}: invalid variable name {name!r}")
    causality = e["causality"]
    if causality not in _CAUSALITIES:
        raise ValueError(f"{path}: {name}: unknown causality {causality!r}")
    if causality == "parameter":
        vkind = "t" if e.get("variability") == "tunable" else "p"
    else:
        vkind = _KIND_OF_CAUSALITY.get(causality) or ("x" if e.get("state") else "l")
    if vkind in ("p", "t", "i") and "start" not in e:
        raise ValueError(f"{path}: {name} needs a start value")
    if vkind == "x" and sampled:
        raise ValueError(f"{path}: {name}: a sampled model has no continuous states")
    if e.get("variability") == "discrete" and vkind != "l":
        raise ValueError(f"{path}: {name}: only locals can be declared discrete")
    if "dependencies" in e and vkind != "o":
        raise ValueError(f"{path}: {name}: only outputs declare dependencies")
    return vkind


def _variable(path: Path, e: dict, *, vr: int, vkind: str) -> Variable:
    name = e["name"]
    var = Variable(
        name=name,
        vr=vr,
        kind=vkind,
        start=float(e["start"]) if vkind in ("p", "t", "i", "x") and "start" in e else None,
        unit=e.get("unit"),
        description=e.get("description", ""),
        nominal=float(e.get("nominal", 1.0)),
        discrete=e.get("variability") == "discrete",
        dependencies=tuple(e.get("dependencies", ())),
        min=float(e["min"]) if "min" in e else None,
        max=float(e["max"]) if "max" in e else None,
        type=e.get("type", "Real"),
    )
    if var.type not in TYPES:
        raise ValueError(f"{path}: {name}: type must be one of {', '.join(TYPES)}")
    if var.type != "Real" and vkind in ("x", "p", "t"):
        raise ValueError(f"{path}: {name}: states and parameters are Real")
    if (var.min is not None or var.max is not None) and vkind != "i":
        raise ValueError(f"{path}: {name}: only inputs declare a validity range")
    return var


def _derivative(state: Variable, e: dict, *, vr: int) -> Variable:
    return Variable(
        name=f"der({state.name})",
        vr=vr,
        kind="d",
        unit=f"{e['unit']}/s" if e.get("unit") else "1/s",
        description=f"Time derivative of {state.name}",
        derivative_of=state.vr,
    )


def _check_names(path: Path, variables: list[Variable]) -> None:
    """Names are unique; outputs depend on inputs only."""
    names = [v.name for v in variables]
    if len(set(names)) != len(names):
        raise ValueError(f"{path}: duplicate variable names")
    inputs = {v.name for v in variables if v.kind == "i"}
    for v in variables:
        if set(v.dependencies) - inputs:
            raise ValueError(f"{path}: {v.name} depends on names that are no inputs")


def _c_double(x: float) -> str:
    return repr(float(x))


def generate_header(spec: ModelSpec) -> str:
    """The text of model_vars.h for the model's C file and the glue."""
    states, ders = spec.states, spec.derivatives
    lines = [
        f"/* Generated from {spec.name}/model.json by models/spec.py. Do not edit. */",
        "#ifndef MODEL_VARS_H",
        "#define MODEL_VARS_H",
        f'#define MODEL_IDENTIFIER "{spec.name}"',
        f'#define MODEL_GUID "{spec.guid}"',
        f"#define N_VARS {len(spec.variables)}",
        f"#define N_STATES {len(states)}",
        f"#define N_DELAYS {spec.delays}",
    ]
    if spec.sampled:
        lines.append("#define MODEL_SAMPLED 1")
    if spec.checks_outputs:
        lines.append("#define MODEL_CHECKS_OUTPUTS 1")
    if spec.checks_derivatives:
        lines.append("#define MODEL_CHECKS_DERIVATIVES 1")
    if spec.events:
        lines.append("#define MODEL_EVENTS 1")
    lines.append(f"#define N_EVENT_INDICATORS {len(spec.event_indicators)}")
    lines += _log_header(spec)
    if spec.stops_at_stop_time:
        stop = float(spec.default_experiment["stopTime"])
        lines.append(f"#define MODEL_STOP_TIME {_c_double(stop)}")
    lines += [f"#define VR_{v.c_name} {v.vr}" for v in spec.variables]
    starts = ", ".join(_c_double(v.start if v.start is not None else 0.0) for v in spec.variables)
    kinds = "".join(v.kind for v in spec.variables)
    types = "".join(TYPES[v.type] for v in spec.variables)
    names = ", ".join(json.dumps(v.name) for v in spec.variables)
    lines += [
        "#ifdef LOOPCHECK_GLUE",
        f"static const double START_VALUES[N_VARS] = {{{starts}}};",
        f'static const char VAR_KIND[N_VARS + 1] = "{kinds}";',
        f'static const char VAR_TYPE[N_VARS + 1] = "{types}";',
        'static const char VAR_DISCRETE[N_VARS + 1] = "'
        + "".join("1" if v.variability == "discrete" else "0" for v in spec.variables)
        + '";',
        f"static const char *const VAR_NAMES[N_VARS] = {{{names}}};",
        "static const double VAR_MIN[N_VARS] = {"
        + ", ".join("-INFINITY" if v.min is None else _c_double(v.min) for v in spec.variables)
        + "};",
        "static const double VAR_MAX[N_VARS] = {"
        + ", ".join("INFINITY" if v.max is None else _c_double(v.max) for v in spec.variables)
        + "};",
        "static const unsigned STATE_VRS[N_STATES] = {"
        + ", ".join(str(v.vr) for v in states)
        + "};",
        "static const unsigned DERIVATIVE_VRS[N_STATES] = {"
        + ", ".join(str(v.vr) for v in ders)
        + "};",
        "static const double STATE_NOMINALS[N_STATES] = {"
        + ", ".join(_c_double(v.nominal) for v in states)
        + "};",
        "#endif",
        "#endif",
        "",
    ]
    return "\n".join(lines)


def _log_header(spec: ModelSpec) -> list[str]:
    """The log categories for the glue: their names, the one errors and the one other messages
    are logged under (the first whose name says error, status or level 1; "logAll" or the
    last), and whether messages are filtered by them."""
    names = list(spec.log_categories) or ["logStatusError", "logAll"]
    error = next((i for i, n in enumerate(names) if re.search(r"error|status|level1$", n, re.I)), 0)
    info = names.index("logAll") if "logAll" in names else len(names) - 1
    lines = [
        f"#define N_LOG_CATEGORIES {len(names)}",
        f"#define LOG_ERROR_CATEGORY {error}",
        f"#define LOG_INFO_CATEGORY {info}",
        "#define LOG_CATEGORY_NAMES {" + ", ".join(json.dumps(n) for n in names) + "}",
    ]
    if spec.log_filtered:
        lines.append("#define LOG_FILTERED 1")
    return lines


def _variable_attributes(v: Variable) -> str:
    """Name, value reference, description, causality, variability, initial: the same in
    FMI 2.0 (on ScalarVariable) and FMI 3.0 (on Float64)."""
    attrs = (
        f'name={quoteattr(v.name)} valueReference="{v.vr}"'
        f" description={quoteattr(v.description)}"
        f' causality="{v.causality}" variability="{v.variability}"'
    )
    if v.initial and v.kind != "T":
        attrs += f' initial="{v.initial}"'
    return attrs


def _value_attributes(v: Variable, *, derivative: int | None) -> str:
    """Unit, validity range, start, nominal and the derivative's state (an index in FMI 2.0,
    a value reference in FMI 3.0): FMI 2.0 puts them on Real, FMI 3.0 on Float64."""
    attrs = ""
    if v.unit and v.unit != "1" and v.type in ("Real", "Float32"):
        attrs += f" unit={quoteattr(v.unit)}"
    if v.min is not None:
        attrs += f' min="{_fmt(v.min)}"'
    if v.max is not None:
        attrs += f' max="{_fmt(v.max)}"'
    if v.kind in ("p", "t", "i"):
        attrs += f' start="{_start(v)}"'
    if v.kind == "x" and v.nominal != 1.0:
        attrs += f' nominal="{_fmt(v.nominal)}"'
    if v.kind == "d":
        attrs += f' derivative="{derivative}"'
    return attrs


def _fmt(x: float) -> str:
    return repr(float(x))


def _start(v: Variable) -> str:
    if v.type == "Boolean":
        return "true" if v.start else "false"
    if v.type == "Int32":
        return str(int(v.start))
    return _fmt(v.start)


def _element(v: Variable, fmi_version: str) -> str:
    """The type element of a variable: Real/Integer/Boolean in FMI 2.0, Float64/Float32/
    Int32/Boolean in FMI 3.0."""
    if fmi_version == "2.0":
        return {"Int32": "Integer", "Boolean": "Boolean"}.get(v.type, "Real")
    return {"Real": "Float64"}.get(v.type, v.type)


def _unit_definitions(spec: ModelSpec) -> list[str]:
    """The <UnitDefinitions> lines of both versions (none without units)."""
    units = _units(spec)
    if not units:
        return []
    return [
        "  <UnitDefinitions>",
        *(f"    <Unit name={quoteattr(u)}/>" for u in units),
        "  </UnitDefinitions>",
    ]


def _units(spec: ModelSpec) -> list[str]:
    return sorted({v.unit for v in spec.variables if v.unit and v.unit != "1"})


def _log_categories(spec: ModelSpec) -> list[str]:
    """The LogCategories element (the same in FMI 2.0 and 3.0), if the model declares any."""
    if not spec.log_categories:
        return []
    items = [f"    <Category name={quoteattr(c)}/>" for c in spec.log_categories]
    return ["  <LogCategories>", *items, "  </LogCategories>"]


def _experiment(spec: ModelSpec) -> str:
    attrs = "".join(f" {k}={quoteattr(_fmt(v))}" for k, v in spec.default_experiment.items())
    return f"  <DefaultExperiment{attrs}/>"


def generate_model_description(spec: ModelSpec, fmi_version: str) -> str:
    """The modelDescription.xml text for FMI "2.0" or "3.0"."""
    if fmi_version == "2.0":
        return _xml_fmi2(spec)
    if fmi_version == "3.0":
        return _xml_fmi3(spec)
    raise ValueError(f"unsupported FMI version {fmi_version!r}")


def _variable_step(spec: ModelSpec) -> str:
    # A sampled model's difference equations hold for its own sample time only.
    return "false" if spec.sampled else "true"


def _deps2(spec: ModelSpec, v: Variable, index: dict[int, int]) -> str:
    """FMI 2.0 dependencies of an output (ScalarVariable indices); none declared: all."""
    if not v.dependencies:
        return ""
    refs = " ".join(str(index[spec.variable(n).vr]) for n in v.dependencies)
    return f' dependencies="{refs}"'


def _deps3(spec: ModelSpec, v: Variable) -> str:
    """FMI 3.0 dependencies of an output (value references); none declared: all."""
    if not v.dependencies:
        return ""
    return f' dependencies="{" ".join(str(spec.variable(n).vr) for n in v.dependencies)}"'


def _header_attrs(spec: ModelSpec) -> str:
    return (
        f" modelName={quoteattr(spec.name)}"
        f" description={quoteattr(spec.title + '. ' + spec.description)}"
        f' generationTool="{GENERATION_TOOL}"'
        ' variableNamingConvention="structured"'
    )


def _xml_fmi2(spec: ModelSpec) -> str:
    index = {v.vr: i + 1 for i, v in enumerate(spec.variables)}  # 1-based ScalarVariable index
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="2.0"{_header_attrs(spec)}'
        f' guid="{spec.guid}" numberOfEventIndicators="{len(spec.event_indicators)}">',
    ]
    if not spec.sampled:
        out.append(
            f'  <ModelExchange modelIdentifier="{spec.name}" canGetAndSetFMUstate="true"'
            ' canSerializeFMUstate="false" providesDirectionalDerivative="false"/>'
        )
    out.append(
        f'  <CoSimulation modelIdentifier="{spec.name}"'
        f' canHandleVariableCommunicationStepSize="{_variable_step(spec)}"'
        ' canGetAndSetFMUstate="true"'
        ' canSerializeFMUstate="false" providesDirectionalDerivative="false"/>'
    )
    out += _unit_definitions(spec)
    out += _log_categories(spec)
    out.append(_experiment(spec))
    out.append("  <ModelVariables>")
    for v in spec.variables:
        real = _value_attributes(v, derivative=index.get(v.derivative_of))
        out.append(
            f"    <ScalarVariable {_variable_attributes(v)}>"
            f"<{_element(v, '2.0')}{real}/></ScalarVariable>"
        )
    out.append("  </ModelVariables>")
    out.append("  <ModelStructure>")
    outputs = [v for v in spec.variables if v.kind == "o"]
    if outputs:
        out.append("    <Outputs>")
        out += [f'      <Unknown index="{index[v.vr]}"{_deps2(spec, v, index)}/>' for v in outputs]
        out.append("    </Outputs>")
    if spec.derivatives:
        out.append("    <Derivatives>")
        out += [f'      <Unknown index="{index[v.vr]}"/>' for v in spec.derivatives]
        out.append("    </Derivatives>")
    initial = [v for v in spec.variables if v.kind in ("o", "x", "d")]
    out.append("    <InitialUnknowns>")
    out += [f'      <Unknown index="{index[v.vr]}"/>' for v in initial]
    out.append("    </InitialUnknowns>")
    out.append("  </ModelStructure>")
    out.append("</fmiModelDescription>")
    return "\n".join(out) + "\n"


def _xml_fmi3(spec: ModelSpec) -> str:
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="3.0"{_header_attrs(spec)}'
        f' instantiationToken="{spec.guid}">',
    ]
    if not spec.sampled:
        out.append(
            f'  <ModelExchange modelIdentifier="{spec.name}" canGetAndSetFMUState="true"'
            ' canSerializeFMUState="false" needsCompletedIntegratorStep="true"/>'
        )
    out.append(
        f'  <CoSimulation modelIdentifier="{spec.name}"'
        f' canHandleVariableCommunicationStepSize="{_variable_step(spec)}"'
        ' canGetAndSetFMUState="true"'
        ' canSerializeFMUState="false" hasEventMode="false" providesIntermediateUpdate="false"/>'
    )
    out += _unit_definitions(spec)
    out += _log_categories(spec)
    out.append(_experiment(spec))
    out.append("  <ModelVariables>")
    for v in spec.variables:
        attrs = _variable_attributes(v) + _value_attributes(v, derivative=v.derivative_of)
        out.append(f"    <{_element(v, '3.0')} {attrs}/>")
    out.append("  </ModelVariables>")
    out.append("  <ModelStructure>")
    out += [
        f'    <Output valueReference="{v.vr}"{_deps3(spec, v)}/>'
        for v in spec.variables
        if v.kind == "o"
    ]
    out += [f'    <ContinuousStateDerivative valueReference="{v.vr}"/>' for v in spec.derivatives]
    out += [
        f'    <InitialUnknown valueReference="{v.vr}"/>'
        for v in spec.variables
        if v.kind in ("o", "x", "d")
    ]
    out += [
        f'    <EventIndicator valueReference="{spec.variable(n).vr}"/>'
        for n in spec.event_indicators
    ]
    out.append("  </ModelStructure>")
    out.append("</fmiModelDescription>")
    return "\n".join(out) + "\n"
