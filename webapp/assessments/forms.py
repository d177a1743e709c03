"""Small forms: FMU and series uploads, and the edit-as-JSON view (validated by the engine,
not here)."""

from __future__ import annotations

from django import forms

from assessment.config import jsonguard
from assessment.errors import ConfigError


class SystemModelForm(forms.Form):
    name = forms.CharField(
        max_length=200, required=False, help_text="Default: the model's own name."
    )
    description = forms.CharField(required=False, widget=forms.Textarea(attrs={"rows": 2}))
    file = forms.FileField(label="FMU file (.fmu)")


class SeriesForm(forms.Form):
    name = forms.CharField(max_length=200, required=False, help_text="Default: the file's name.")
    description = forms.CharField(required=False, widget=forms.Textarea(attrs={"rows": 2}))
    file = forms.FileField(label="csv file with a header row")


class JsonConfigForm(forms.Form):
    system_model = forms.ModelChoiceField(
        queryset=None,
        required=False,
        empty_label="(none: the config names a bundled system type or model)",
        label="Uploaded system model",
        help_text="Its FMU is filled into system.fmu when the assessment runs.",
    )
    config = forms.CharField(
        widget=forms.Textarea(attrs={"rows": 30, "class": "code", "spellcheck": "false"})
    )

    def __init__(self, *args, site_models, **kwargs):
        super().__init__(*args, **kwargs)
        self.fields["system_model"].queryset = site_models

    def clean_config(self) -> dict:
        text = self.cleaned_data["config"]
        try:
            data = jsonguard.parse(text)  # size and depth limits before parsing
        except ConfigError as exc:
            raise forms.ValidationError(exc.issues[0].message) from None
        issues = jsonguard.nonfinite_issues(data)
        if issues:
            raise forms.ValidationError("; ".join(f"{i.pointer}: {i.message}" for i in issues))
        if not isinstance(data, dict):
            raise forms.ValidationError("a config must be a JSON object")
        return data
