"""The "new assessment" form: fields that each edit one place (JSON pointer) of a config.

The form holds no rule of the method: choices, help texts and the parameters of each signal
function come from the one JSON Schema (``assessment.config.schema()``), and the config it
builds is validated by ``assessment.config.loading.load_config``; every issue it reports is shown at
the field whose pointer it concerns. Parts of a config the form has no field for (constant
inputs, FMU parameters, CSV series, ...) are kept as they are.
"""

from __future__ import annotations

import copy
import re
from collections.abc import Iterable
from functools import lru_cache
from typing import Any

from django import forms
from django.utils import formats

from assessment.config.loading import deep_merge, fill_defaults, load_config, schema
from assessment.errors import ConfigError, ConfigIssue
from models.registry import system_type

EDITABLE_FUNCTIONS = ("constant", "step", "ramp", "sine", "pulse")


# --------------------------------------------------------------------------- schema facts


@lru_cache(maxsize=1)
def _schema() -> dict:
    return schema()


def _node(path: str) -> dict:
    """The schema node at a "$defs/..." path."""
    node: Any = _schema()
    for part in path.split("/"):
        node = node[part]
    return node


def enum_choices(path: str) -> list[tuple[str, str]]:
    return [(v, v) for v in _node(path)["enum"]]


def description(path: str) -> str:
    try:
        return _node(path).get("description", "")
    except KeyError:
        return ""


def _deref(node: dict) -> dict:
    while isinstance(node, dict) and "$ref" in node:
        node = _node(node["$ref"].lstrip("#/"))
    return node


def _branches(node: dict) -> list[dict]:
    """``node`` and every subschema that may add properties to it (oneOf, anyOf, allOf/then)."""
    node = _deref(node)
    out = [node]
    for key in ("oneOf", "anyOf", "allOf"):
        for sub in node.get(key, []):
            out += _branches(sub)
    if "then" in node:
        out += _branches(node["then"])
    return out


def schema_has(pointer: str) -> bool:
    """True when the schema defines the object property at ``pointer`` (e.g. /doe/seed)."""
    nodes = [_schema()]
    for part in [p for p in pointer.split("/") if p]:
        found = []
        for node in nodes:
            for branch in _branches(node):
                if part in branch.get("properties", {}):
                    found.append(branch["properties"][part])
        if not found:
            return False
        nodes = found
    return True


@lru_cache(maxsize=1)
def signal_parameters() -> dict[str, list[str]]:
    """Signal function -> its parameter names (numbers or ranges), read from the schema."""
    out: dict[str, list[str]] = {}
    for branch in _node("$defs/signal")["allOf"]:
        function = branch["if"]["properties"]["function"]["const"]
        props = branch["then"]["properties"]
        out[function] = [
            name
            for name, spec in props.items()
            if isinstance(spec, dict) and spec.get("$ref") == "#/$defs/param"
        ]
    return out


def all_signal_parameters() -> list[str]:
    seen: list[str] = []
    for function in EDITABLE_FUNCTIONS:
        for name in signal_parameters().get(function, []):
            if name not in seen:
                seen.append(name)
    return seen


# --------------------------------------------------------------------------- pointers


def get_at(data: Any, pointer: str, default: Any = None) -> Any:
    """The value at a JSON pointer ("/a/0/b"), or ``default``."""
    node = data
    for part in [p for p in pointer.split("/") if p]:
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        else:
            return default
    return node


def set_at(data: dict, pointer: str, value: Any) -> None:
    """Set the value at a JSON pointer of objects, creating objects on the way."""
    parts = [p for p in pointer.split("/") if p]
    node = data
    for part in parts[:-1]:
        if not isinstance(node.get(part), dict):
            node[part] = {}
        node = node[part]
    node[parts[-1]] = value


def validate(config: dict, *, passes: int = 6) -> list[ConfigIssue]:
    """Every problem ``load_config`` finds in an engine config (empty list: it is valid).

    ``load_config`` checks in stages (schema, then the rules between values, then the model)
    and stops at the first stage with a problem. To report everything in one pass, the values
    it names are taken out (their defaults, or a stand-in the schema accepts, take their place)
    and the config is checked again, up to ``passes`` times; a later problem at a place already
    named is not repeated.
    """
    found: list[ConfigIssue] = []
    current = copy.deepcopy(config)
    for _ in range(passes):
        issues = _issues(current)
        if not issues:
            break
        named = [i.pointer for i in found]
        new = [i for i in issues if not _covered(i.pointer, named)]
        if new:
            found += new
            for issue in new:
                drop_at(current, issue.pointer)
        elif not _stand_in(current, [i.pointer for i in issues]):
            break
    return found


def _issues(config: dict) -> list[ConfigIssue]:
    try:
        load_config(config)
    except ConfigError as exc:
        return list(exc.issues)
    return []


def _covered(pointer: str, named: list[str]) -> bool:
    return any(pointer == p or pointer.startswith(p + "/") for p in named)


#: Values tried in place of a required value that was taken out (the first the schema takes).
_STAND_INS = (1.0, 100.0, 0.0)


def _stand_in(config: dict, pointers: list[str]) -> bool:
    """Put a value the checks accept at each pointer; False when none was found."""
    changed = False
    for pointer in dict.fromkeys(pointers):
        if any(p.isdigit() for p in pointer.split("/")):
            drop_at(config, pointer)  # inside a list: its item is left as it is
            continue
        for value in _STAND_INS:
            set_at(config, pointer, value)
            if not any(_covered(i.pointer, [pointer]) for i in _issues(config)):
                changed = True
                break
        else:
            drop_at(config, pointer)
    return changed


def drop_at(data: Any, pointer: str) -> None:
    """Remove the value at a JSON pointer of objects (nothing when there is none)."""
    parts = [p for p in pointer.split("/") if p]
    node = data
    for part in parts[:-1]:
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        else:
            return
    if parts and isinstance(node, dict):
        node.pop(parts[-1], None)


def full_config(config: dict) -> dict:
    """The config with its system type's preset merged under it and the defaults filled in.

    Used for a form's initial values; tolerant of configs that do not validate yet.
    """
    merged = copy.deepcopy(config)
    system = merged.get("system")
    name = system if isinstance(system, str) else (system or {}).get("type")
    if isinstance(name, str):
        try:
            preset = system_type(name)
        except KeyError:
            preset = {}
        user = dict(merged)
        user["system"] = {"type": name} if isinstance(system, str) else system
        merged = deep_merge(preset, user)
    try:
        return fill_defaults(merged)
    except Exception:  # noqa: BLE001 - an invalid config keeps what it has
        return merged


# --------------------------------------------------------------------------- fields


class DecimalInput(forms.TextInput):
    """A text box for a number: a browser's number box would turn "1,5" into 15 or nothing
    without a word; here the server reads what was typed and says what is wrong."""

    input_type = "text"

    def __init__(self, attrs=None):
        super().__init__({"inputmode": "decimal", "autocomplete": "off", **(attrs or {})})


class NumberField(forms.FloatField):
    """A float typed by a person: "1,5" is 1.5 where the locale's decimal separator is a
    comma, and refused with a hint elsewhere (never read as 15)."""

    widget = DecimalInput

    def to_python(self, value):
        if isinstance(value, str):
            text = value.strip().replace("\u2212", "-")
            comma = formats.get_format("DECIMAL_SEPARATOR") == ","
            if re.fullmatch(r"[-+]?\d*,\d+", text):
                if not comma:
                    raise forms.ValidationError(
                        f"write {text.replace(',', '.')} with a point: the decimal separator "
                        "is a point",
                        code="decimal_comma",
                    )
                text = text.replace(",", ".")
            value = text
        return super().to_python(value)


def label_ranges(form: forms.Form) -> None:
    """Name both boxes of each range field for screen readers: "<label>: value or minimum"
    and "<label>: maximum" (the visible label points at the first box only)."""
    for field in form.fields.values():
        if isinstance(field.widget, RangeWidget):
            low, high = field.widget.widgets
            low.attrs["aria-label"] = f"{field.label}: value or minimum"
            high.attrs["aria-label"] = f"{field.label}: maximum"


class RangeWidget(forms.MultiWidget):
    """Two number inputs: a fixed value (left only) or a range min..max."""

    template_name = "widgets/range.html"

    def __init__(self, attrs=None):
        base = {"class": "num"}
        super().__init__(
            [
                DecimalInput(attrs={**base, "placeholder": "value / min"}),
                DecimalInput(attrs={**base, "placeholder": "max"}),
            ],
            attrs,
        )

    def decompress(self, value):
        if isinstance(value, dict):
            return [value.get("min"), value.get("max")]
        if isinstance(value, list | tuple):
            return list(value) + [None] * (2 - len(value))
        return [value, None]


class RangeField(forms.MultiValueField):
    """A signal parameter: a number, or {"min", "max"} when both are given (sampled by the DOE)."""

    widget = RangeWidget

    def __init__(self, **kwargs):
        kwargs.setdefault("required", False)
        super().__init__(
            fields=(NumberField(required=False), NumberField(required=False)),
            require_all_fields=False,
            **kwargs,
        )

    def compress(self, data_list):
        lo, hi = (list(data_list) + [None, None])[:2]
        if lo is None and hi is None:
            return None
        if hi is None:
            return lo
        if lo is None:
            return {"max": hi}  # the schema says what is missing, at this field
        return {"min": lo, "max": hi}


class BoundsField(RangeField):
    """Bounds [lo, hi] (both required by the schema)."""

    def compress(self, data_list):
        lo, hi = (list(data_list) + [None, None])[:2]
        if lo is None and hi is None:
            return None
        return [lo, hi]


def _choices(names: Iterable[str], *, blank: str | None = None) -> list[tuple[str, str]]:
    out = [("", blank)] if blank is not None else []
    return out + [(n, n) for n in names]


class PointerForm(forms.Form):
    """A form whose fields carry the JSON pointer they edit (``field.pointer``)."""

    pointers: dict[str, str] = {}

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.field_pointers = dict(self.pointers)

    def put_issue(self, issue: ConfigIssue) -> bool:
        """Attach ``issue`` to the field with the longest pointer that contains it."""
        best, best_len = None, -1
        for name, pointer in self.field_pointers.items():
            if name not in self.fields:
                continue
            if (issue.pointer == pointer or issue.pointer.startswith(pointer + "/")) and len(
                pointer
            ) > best_len:
                best, best_len = name, len(pointer)
        if best is None:
            return False
        if best not in self.errors:  # a box that did not read as a value says so already
            self.add_error(best, issue.message)
        return True


class SignalForm(PointerForm):
    """One input function: the setpoint r(t) or a disturbance z(t)."""

    function = forms.ChoiceField(choices=[(f, f) for f in EDITABLE_FUNCTIONS])

    def __init__(
        self,
        *args,
        base_pointer: str = "/doe/setpoint",
        variables: list[str] | None = None,
        **kwargs,
    ):
        self.base_pointer = base_pointer
        self.with_variable = variables is not None
        super().__init__(*args, **kwargs)
        if self.with_variable:
            self.fields["variable"] = forms.ChoiceField(
                choices=_choices(variables, blank="(none)"), required=False, label="FMU input"
            )
            self.fields = {"variable": self.fields.pop("variable"), **self.fields}
            self.fields["function"].required = False
        for name in all_signal_parameters():
            self.fields[name] = RangeField(label=name)
            functions = [f for f in EDITABLE_FUNCTIONS if name in signal_parameters().get(f, [])]
            self.fields[name].functions = " ".join(functions)
        self.set_pointer(base_pointer)
        label_ranges(self)

    def set_pointer(self, base_pointer: str) -> None:
        self.base_pointer = base_pointer
        self.field_pointers = {name: f"{base_pointer}/{name}" for name in self.fields}

    @property
    def is_blank(self) -> bool:
        return self.with_variable and not self.cleaned_data.get("variable")

    def spec(self) -> dict:
        """The signal spec of the boxes that read as values (a box with an error is left out:
        the config keeps no half-typed value)."""
        data = getattr(self, "cleaned_data", {})
        function = data.get("function") or "constant"
        spec: dict[str, Any] = {"function": function}
        if self.with_variable:
            spec["variable"] = data.get("variable")
        for name in signal_parameters().get(function, []):
            if data.get(name) is not None:
                spec[name] = data[name]
        return spec

    @staticmethod
    def initial_for(spec: dict | None) -> dict:
        if not spec:
            return {}
        return {
            k: v
            for k, v in spec.items()
            if k == "function" or k == "variable" or k in all_signal_parameters()
        }


class DisturbanceForm(SignalForm):
    def __init__(self, *args, variables: list[str] | None = None, **kwargs):
        super().__init__(
            *args, variables=variables or [], base_pointer="/doe/disturbances/0", **kwargs
        )


DisturbanceFormSet = forms.formset_factory(DisturbanceForm, extra=1, can_delete=True, max_num=20)


class ConfigForm(PointerForm):
    """The scalar settings of a config: name, mapping, controller, DOE, simulation, KPI."""

    pointers = {
        "name": "/name",
        "description": "/description",
        "y": "/system/y",
        "u": "/system/u",
        "r": "/system/r",
        "u_scale": "/system/u_scale",
        "kp": "/controller/kp",
        "ti": "/controller/ti",
        "td": "/controller/td",
        "u_min": "/controller/u_min",
        "u_max": "/controller/u_max",
        "action": "/controller/action",
        "anti_windup": "/controller/anti_windup",
        "sample_time": "/controller/sample_time",
        "n_scenarios": "/doe/n_scenarios",
        "method": "/doe/method",
        "seed": "/doe/seed",
        "sim_time": "/simulation/time",
        "initialization_time": "/simulation/initialization_time",
        "step": "/simulation/step",
        "ref_kp": "/simulation/reference/kp",
        "ref_ti": "/simulation/reference/ti",
        "ref_td": "/simulation/reference/td",
        "max_evaluations": "/simulation/reference/max_evaluations",
        "kpi_index": "/kpi/index",
        "worst_count": "/kpi/worst_cases/count",
        "eta_below": "/kpi/worst_cases/eta_below",
    }
    #: Fields where an empty box means JSON null rather than "leave out".
    nullable = {"ti", "r", "sample_time", "eta_below"}

    name = forms.CharField(max_length=200)
    description = forms.CharField(required=False, widget=forms.Textarea(attrs={"rows": 2}))
    y = forms.ChoiceField(label="y (process variable, FMU output)")
    u = forms.ChoiceField(label="u (controller output, FMU input)")
    r = forms.ChoiceField(label="r (setpoint FMU input, if any)", required=False)
    u_scale = NumberField(required=False, label="u scale")
    kp = NumberField(label="Kp (%/K)")
    ti = NumberField(required=False, label="Ti (s, empty: no integral action)")
    td = NumberField(required=False, label="Td (s)")
    u_min = NumberField(required=False, label="u min (%)")
    u_max = NumberField(required=False, label="u max (%)")
    action = forms.ChoiceField()
    anti_windup = forms.ChoiceField(label="anti-windup")
    sample_time = NumberField(required=False, label="sample time (s, empty: every step)")
    n_scenarios = forms.IntegerField(label="scenarios")
    method = forms.ChoiceField(label="DOE method")
    seed = forms.IntegerField(required=False)
    sim_time = NumberField(label="simulation time (s)")
    initialization_time = NumberField(label="initialization time (s)")
    step = NumberField(label="communication step (s)")
    ref_kp = BoundsField(label="reference Kp bounds (%/K)")
    ref_ti = BoundsField(label="reference Ti bounds (s)")
    ref_td = BoundsField(label="reference Td bounds (s)")
    max_evaluations = forms.IntegerField(required=False, label="optimiser evaluations per scenario")
    kpi_index = forms.ChoiceField(label="index KPI")
    worst_count = forms.IntegerField(required=False, label="worst cases")
    eta_below = NumberField(required=False, label="also worst: η below")

    def __init__(self, *args, outputs: list[str], inputs: list[str], **kwargs):
        super().__init__(*args, **kwargs)
        # A field whose place the schema no longer has is not offered.
        self.pointers = {k: v for k, v in type(self).pointers.items() if schema_has(v)}
        for name in list(self.fields):
            if name not in self.pointers:
                del self.fields[name]
        self.field_pointers = dict(self.pointers)
        self._describe()
        self.fields["y"].choices = _choices(outputs)
        self.fields["u"].choices = _choices(inputs)
        self.fields["r"].choices = _choices(inputs, blank="(none: the controller gets r)")
        self.fields["action"].choices = enum_choices("$defs/pid/properties/action")
        self.fields["anti_windup"].choices = enum_choices("$defs/pid/properties/anti_windup")
        self.fields["method"].choices = enum_choices("$defs/doe/properties/method")
        self.fields["kpi_index"].choices = enum_choices("$defs/kpi/properties/index")
        label_ranges(self)

    def _describe(self) -> None:
        helps = {
            "action": "$defs/pid/properties/action",
            "u_scale": "$defs/system/properties/u_scale",
            "kpi_index": "$defs/kpi/properties/index",
            "initialization_time": "$defs/simulation/properties/initialization_time",
        }
        for name, path in helps.items():
            if name in self.fields:
                self.fields[name].help_text = description(path)

    @classmethod
    def initial_from(cls, full: dict) -> dict:
        """Initial values from a full config."""
        initial = {}
        for name, pointer in cls.pointers.items():
            value = get_at(full, pointer)
            if value is not None:
                initial[name] = value
        return initial

    def apply(self, config: dict) -> None:
        """Write the cleaned values into ``config`` (a user config, edited in place)."""
        if isinstance(config.get("system"), str):
            config["system"] = {"type": config["system"]}
        for name, pointer in self.pointers.items():
            if name in self.errors:
                continue  # a box that did not read as a value leaves the config as it was
            value = self.cleaned_data.get(name)
            if value in (None, "") and name not in self.nullable:
                continue
            if value == "" and name in self.nullable:
                value = None
            set_at(config, pointer, value)
        config.setdefault("controller", {}).setdefault("type", "pid")


def place_issues(issues: list[ConfigIssue], forms_: list[PointerForm]) -> list[ConfigIssue]:
    """Attach each issue to the form field it concerns; returns those no field took."""
    left = []
    for issue in issues:
        if not any(form.put_issue(issue) for form in forms_):
            left.append(issue)
    return left


def error_summary(forms_) -> list[dict]:
    """Every field error of the forms, in page order: {"label", "message", "anchor"}."""
    out = []
    for f in forms_:
        for name, errors in f.errors.items():
            if name == "__all__" or name not in f.fields:
                continue
            bound = f[name]
            anchor = bound.id_for_label or bound.auto_id
            if isinstance(bound.field.widget, forms.MultiWidget):
                anchor = f"{bound.auto_id}_0"  # the first box of a range
            label = bound.label
            prefix = getattr(f, "prefix", None)
            if prefix and prefix.startswith("z-"):
                label = f"disturbance {int(prefix[2:]) + 1}: {label}"
            elif prefix == "sp":
                label = f"setpoint: {label}"
            out.extend({"label": label, "message": e, "anchor": anchor} for e in errors)
    return out
