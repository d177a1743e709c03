"""The measured data's page forms: a trend upload, and the mapping and calibration request read
from the posted rows (one row per point, tuner or class)."""

from __future__ import annotations

from django import forms

from assessment.measured.units import UnitError, canonical
from webapp.measured.trendfile import DECIMALS, DUPLICATES, ORDERS, SEPARATORS, variables
from webapp.sites.models import TemperatureUnit

N_TUNERS = 6
N_CLASSES = 3


class TrendUploadForm(forms.Form):
    name = forms.CharField(max_length=200, required=False, help_text="Default: the file's name.")
    system_model = forms.ModelChoiceField(
        queryset=None, required=False, help_text="The site's FMU the trend is of."
    )
    system_type = forms.ChoiceField(
        required=False,
        label="or a bundled system type",
        help_text="A bundled plant instead: its FMU is stored for the site with the trend.",
    )
    file = forms.FileField(label="trend csv")
    timezone = forms.CharField(
        required=False,
        initial="Europe/Berlin",
        help_text="IANA name, for local times without an offset.",
    )
    time_column = forms.CharField(required=False, help_text="Default: detected.")
    step = forms.FloatField(initial=60.0, min_value=1e-3, help_text="Resampling step (s).")
    max_gap = forms.FloatField(
        initial=900.0, min_value=1e-3, help_text="A longer silence (s) is a gap, cut out."
    )
    change_of_value = forms.CharField(
        required=False, help_text="Points logged on change only, comma separated."
    )
    separator = forms.ChoiceField(
        required=False,
        choices=[("", "detected")] + [(k, v) for k, v in SEPARATORS.items()],
        help_text="Default: detected over the whole file.",
    )
    decimal = forms.ChoiceField(
        label="decimal mark",
        required=False,
        choices=[("", "detected")] + [(k, v) for k, v in DECIMALS.items()],
        help_text="Default: detected over the whole file (7.500 reads 7500 where the mark is a comma).",
    )
    order = forms.ChoiceField(
        label="time running back",
        required=False,
        choices=list(ORDERS.items()),
        help_text="A row whose time is before the one above it (a clock set back).",
    )
    duplicates = forms.ChoiceField(
        label="repeated time stamps",
        required=False,
        choices=list(DUPLICATES.items()),
    )
    temperature_unit = forms.ChoiceField(
        label="temperatures without a unit",
        required=False,
        choices=TemperatureUnit.choices,
        help_text="A temperature whose column names no unit is in this unit (proposed: the "
        "site's default).",
    )

    def __init__(self, *args, models=None, types=(), **kwargs):
        super().__init__(*args, **kwargs)
        self.fields["system_model"].queryset = models
        self.fields["system_type"].choices = [("", "—"), *types]
        if types and models is not None and not models.exists():
            self.fields["system_type"].initial = types[0][0]

    def clean(self):
        data = super().clean()
        if not data.get("system_model") and not data.get("system_type"):
            self.add_error("system_model", "choose the site's FMU or a bundled system type")
        elif data.get("system_model") and data.get("system_type"):
            self.add_error("system_type", "choose either the site's FMU or a bundled type")
        return data

    def options(self) -> dict:
        d = self.cleaned_data
        keys = ("timezone", "time_column", "step", "max_gap", "change_of_value", "separator")
        return {k: d[k] for k in (*keys, "decimal", "order", "duplicates", "temperature_unit")}


def mapping_rows(trend) -> list[dict]:
    """The mapping form's rows: point, detected unit, mapped variable and unit."""
    rows = []
    for i, p in enumerate(trend.detected.get("points", [])):
        entry = trend.mapping.get(p["name"], {})
        rows.append(
            {
                "index": i,
                "name": p["name"],
                "detected": p.get("unit"),
                "variable": entry.get("variable", ""),
                "unit": entry.get("unit", p.get("unit") or ""),
            }
        )
    return rows


def mapping_from_post(trend, post) -> dict:
    """point -> {"variable", "unit"} of the rows given a variable or a unit (a point without
    an FMU variable, e.g. a setpoint, keeps the unit it is confirmed in)."""
    out = {}
    for row in mapping_rows(trend):
        variable = post.get(f"var-{row['index']}", "").strip()
        unit = post.get(f"unit-{row['index']}", "").strip()
        # An unmapped point keeps a unit the table knows, or one the user typed (checked);
        # an unknown unit the file gave a point nobody maps is no reason to refuse.
        if variable or (unit and (unit != (row["detected"] or "") or known_unit(unit))):
            out[row["name"]] = {"variable": variable, "unit": unit}
    return out


def known_unit(unit: str) -> bool:
    try:
        canonical(unit)
    except UnitError:
        return False
    return True


def goal_rows(trend) -> list[dict]:
    """The mapped points whose variable is an FMU output: the candidate goals."""
    known = variables(trend.system_model)
    return [
        {"index": i, "point": p, "variable": m["variable"]}
        for i, (p, m) in enumerate(sorted(trend.mapping.items()))
        if known.get(m["variable"], {}).get("causality") in ("output", "local")
    ]


def form_rows(trend, post) -> dict:
    """The calibration page's rows as posted (every row as it was typed, for the page shown
    again after an error) or empty: goals (checked, weight), tuners, classes, validation."""
    sent = bool(post)
    goals = [
        {
            **g,
            "checked": bool(post.get(f"goal-{g['index']}")) if sent else True,
            "weight": post.get(f"weight-{g['index']}", "1") if sent else "1",
        }
        for g in goal_rows(trend)
    ]
    tuners = [
        {"j": j, **{k: post.get(f"{k}-{j}", "") for k in ("tuner", "low", "high")}}
        for j in range(N_TUNERS)
    ]
    parts = ("", "-start", "-stop", "-tuners", "-goals")
    classes = [
        {"k": k, **{(p[1:] or "name"): post.get(f"class{p}-{k}", "") for p in parts}}
        for k in range(N_CLASSES)
    ]
    return {
        "goal_rows": goals,
        "tuner_rows": tuners,
        "class_rows": classes,
        "validation": {k: post.get(f"validation-{k}", "") for k in ("start", "stop")},
        "method": post.get("method", "least_squares"),
    }


def _float(post, key: str, errors: list, *, scale: float = 1.0) -> float | None:
    text = post.get(key, "").strip().replace(",", ".")
    if not text:
        return None
    try:
        return float(text) * scale
    except ValueError:
        errors.append(f"{key}: '{text[:20]}' is not a number")
        return None


def _names(text: str) -> list[str]:
    return [n.strip() for n in text.split(",") if n.strip()]


def _goals(trend, post, errors: list[str]) -> list[dict]:
    return [
        {
            "name": g["point"],
            "measured": g["point"],
            "simulated": g["variable"],
            "weight": _float(post, f"weight-{g['index']}", errors) or 1.0,
        }
        for g in goal_rows(trend)
        if post.get(f"goal-{g['index']}")
    ]


def _tuners(post, errors: list[str]) -> list[dict]:
    tuners = []
    for j in range(N_TUNERS):
        name = post.get(f"tuner-{j}", "").strip()
        if name:
            low, high = _float(post, f"low-{j}", errors), _float(post, f"high-{j}", errors)
            tuners.append({"name": name, "bounds": [low, high]})
    return tuners


def _class(post, k: int, name: str, errors: list[str]) -> dict:
    c = {"name": name}
    for part in ("start", "stop"):
        value = _float(post, f"class-{part}-{k}", errors, scale=3600.0)
        if value is not None:
            c[part] = value
    for part in ("tuners", "goals"):
        if names := _names(post.get(f"class-{part}-{k}", "")):
            c[part] = names
    return c


def _classes(post, errors: list[str]) -> list[dict]:
    names = ((k, post.get(f"class-{k}", "").strip()) for k in range(N_CLASSES))
    return [_class(post, k, name, errors) for k, name in names if name]


def _held(post, errors: list[str]) -> dict[str, float]:
    held = {}
    for item in _names(post.get("held", "")):
        name, _, value = item.partition("=")
        try:
            held[name.strip()] = float(value)
        except ValueError:
            errors.append(f"held parameters: '{item[:40]}' is not name=number")
    return held


def _validation(post, errors: list[str]) -> dict | None:
    start = _float(post, "validation-start", errors, scale=3600.0)
    stop = _float(post, "validation-stop", errors, scale=3600.0)
    return None if start is None or stop is None else {"start": start, "stop": stop}


def _budget(post, errors: list[str]) -> dict:
    """The warm-up, evaluation budget and method, where given."""
    options: dict = {}
    for key in ("warmup", "max_evaluations"):
        value = _float(post, key, errors)
        if value is not None:
            options[key] = int(value) if key == "max_evaluations" else value
    if post.get("method"):
        options["method"] = post["method"]
    return options


def request_from_post(trend, post) -> tuple[dict, list[str]]:
    """The calibration request of the page's rows (times in hours from the trend's first
    sample, as seconds in the request) and what could not be read."""
    errors: list[str] = []
    request = {"name": post.get("name", "").strip(), "goals": _goals(trend, post, errors)}
    request["tuners"] = tuners = _tuners(post, errors)
    if classes := _classes(post, errors):
        request["classes"] = classes
    if validation := _validation(post, errors):
        request["validation"] = validation
    request["parameters"] = _held(post, errors)
    request.update(_budget(post, errors))
    if any(None in t["bounds"] for t in tuners):
        errors.append("every tuner needs both bounds")
    return request, errors
