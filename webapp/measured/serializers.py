"""API representations of trends, calibrations and model versions."""

from __future__ import annotations

from drf_spectacular.types import OpenApiTypes
from drf_spectacular.utils import extend_schema_field
from rest_framework import serializers

from webapp.api.serializers import SiteField
from webapp.assessments.models import SystemModel
from webapp.measured.models import Calibration, Trend
from webapp.measured.steps import MAX_STEPS, MAX_WINDOW_S
from webapp.sites import access


@extend_schema_field(OpenApiTypes.INT)
class UploadSiteField(SiteField):
    """A site of the requesting user, by id."""


@extend_schema_field(OpenApiTypes.INT)
class SiteModelField(serializers.PrimaryKeyRelatedField):
    """A system model of the requesting user's sites; others look as if they did not exist."""

    def get_queryset(self):
        return access.visible(SystemModel.objects.all(), self.context["request"].user)


class TrendSerializer(serializers.ModelSerializer):
    class Meta:
        model = Trend
        fields = [
            "id",
            "site",
            "system_model",
            "name",
            "original_filename",
            "sha256",
            "size_bytes",
            "options",
            "detected",
            "mapping",
            "created_at",
        ]
        read_only_fields = fields


class TrendUploadSerializer(serializers.Serializer):
    site = UploadSiteField()
    system_model = SiteModelField()
    file = serializers.FileField()
    name = serializers.CharField(max_length=200, required=False, allow_blank=True)
    timezone = serializers.CharField(required=False, allow_blank=True, allow_null=True)
    time_column = serializers.CharField(required=False, allow_blank=True, allow_null=True)
    step = serializers.FloatField(required=False, default=60.0)
    max_gap = serializers.FloatField(required=False, default=900.0)
    change_of_value = serializers.ListField(child=serializers.CharField(), required=False)
    separator = serializers.ChoiceField(
        choices=[";", ",", "\t"], required=False, allow_null=True, help_text="default: detected"
    )
    decimal = serializers.ChoiceField(
        choices=[",", "."], required=False, allow_null=True, help_text="default: detected"
    )
    order = serializers.ChoiceField(
        choices=["refuse", "sort"],
        required=False,
        help_text="a row whose time runs back: refused (default), or the rows sorted by time",
    )
    duplicates = serializers.ChoiceField(
        choices=["refuse", "mean"],
        required=False,
        help_text="rows with one time stamp: refused (default), or their values averaged",
    )
    temperature_unit = serializers.ChoiceField(
        choices=["degC", "K", "degF"],
        required=False,
        allow_null=True,
        allow_blank=True,
        help_text="the unit of a temperature whose column names none; default: the site's "
        "(none: in its FMU variable's unit)",
    )


class MappingEntrySerializer(serializers.Serializer):
    variable = serializers.CharField(
        allow_blank=True, help_text="FMU variable; empty for a point given only its unit"
    )
    unit = serializers.CharField(required=False, allow_blank=True, default="")


class MappingSerializer(serializers.Serializer):
    mapping = serializers.DictField(child=MappingEntrySerializer())


class LoopSerializer(serializers.Serializer):
    r = serializers.CharField(help_text="setpoint point")
    y = serializers.CharField(help_text="process variable point")
    u = serializers.CharField(help_text="controller output point (%)")
    window = serializers.FloatField(
        required=False,
        default=1800.0,
        min_value=1e-9,
        max_value=MAX_WINDOW_S,
        help_text=f"the assessment window of a step (s), at most {MAX_WINDOW_S:g} (one week)",
    )
    min_size = serializers.FloatField(
        required=False,
        default=0.5,
        min_value=1e-12,
        help_text="the least change of r that is a step (r's unit)",
    )
    steps = serializers.CharField(
        required=False,
        allow_blank=True,
        help_text="step times marked by the user: h from the trend's first sample, comma "
        "separated (e.g. 0.5,2.25); left out, the steps are found by min_size",
    )
    compare = serializers.IntegerField(
        required=False, help_text="another trend of the same FMU: its steps as 'after'"
    )


class StepsQuerySerializer(LoopSerializer):
    limit = serializers.IntegerField(
        required=False,
        default=MAX_STEPS,
        min_value=1,
        max_value=MAX_STEPS,
        help_text=f"steps in this page, at most {MAX_STEPS}",
    )
    offset = serializers.IntegerField(
        required=False, default=0, min_value=0, help_text="the page's first step (0 first)"
    )


class ReplayQuerySerializer(LoopSerializer):
    step = serializers.IntegerField(
        min_value=0, help_text="the step to replay: its number in steps/ (0 first)"
    )
    system_type = serializers.CharField(
        required=False,
        default="reheater-pump-loop",
        help_text="the bundled system type whose loop the trend's FMU runs in",
    )
    kp = serializers.FloatField(help_text="the plant's controller gain (% per unit of y)")
    ti = serializers.FloatField(help_text="the plant's integral time (s)")
    td = serializers.FloatField(required=False, default=0.0, help_text="derivative time (s)")


class StepSerializer(serializers.Serializer):
    t_step = serializers.FloatField()
    time = serializers.CharField()
    r_before = serializers.FloatField()
    r_after = serializers.FloatField()
    window = serializers.FloatField()
    status = serializers.CharField()
    reason = serializers.CharField(allow_null=True)
    kpis = serializers.DictField(child=serializers.FloatField(allow_null=True))
    unit = serializers.CharField(allow_null=True, help_text="of r_before, r_after and y")
    difference_unit = serializers.CharField(
        allow_null=True, help_text="of the KPIs of y (K for a trend in degC)"
    )


class ComparisonRowSerializer(serializers.Serializer):
    name = serializers.CharField()
    before = serializers.FloatField(allow_null=True)
    after = serializers.FloatField(allow_null=True)
    improvement = serializers.FloatField(allow_null=True)


class StepsSerializer(serializers.Serializer):
    loop = serializers.DictField()
    count = serializers.IntegerField(help_text="the steps the trend has")
    offset = serializers.IntegerField()
    limit = serializers.IntegerField()
    next_offset = serializers.IntegerField(allow_null=True, help_text="the next page's offset")
    steps = StepSerializer(many=True)
    comparison = ComparisonRowSerializer(many=True, allow_null=True)


class CalibrationSerializer(serializers.ModelSerializer):
    status = serializers.CharField(
        read_only=True, help_text="queued, running, done, failed or cancelled"
    )
    trend = serializers.PrimaryKeyRelatedField(queryset=Trend.objects.none())
    request = serializers.JSONField(
        help_text="goals, tuners, classes, validation, parameters, warmup, method, seed, "
        "max_evaluations as in assessment/config/schema/calibration.schema.json"
    )

    class Meta:
        model = Calibration
        fields = [
            "id",
            "site",
            "trend",
            "name",
            "request",
            "status",
            "progress",
            "error",
            "model_version",
            "created_at",
            "started_at",
            "finished_at",
        ]
        read_only_fields = [f for f in fields if f not in ("id", "trend", "name", "request")]
        extra_kwargs = {"name": {"required": False}}

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        request = self.context.get("request")
        if request is not None:
            self.fields["trend"].queryset = access.visible(Trend.objects.all(), request.user)


class CalibrationProgressSerializer(serializers.Serializer):
    id = serializers.IntegerField()
    status = serializers.CharField()
    percent = serializers.FloatField()
    phase = serializers.CharField(allow_null=True)
    stage = serializers.CharField(allow_null=True, required=False)
    evaluations = serializers.IntegerField(allow_null=True, required=False)
    objective = serializers.FloatField(allow_null=True, required=False)
    error = serializers.DictField(allow_null=True)


class ModelVersionSerializer(serializers.ModelSerializer):
    calibration = serializers.SerializerMethodField()

    class Meta:
        model = SystemModel
        fields = [
            "id",
            "site",
            "name",
            "description",
            "version",
            "parent",
            "parameters",
            "sha256",
            "calibration",
            "created_at",
        ]
        read_only_fields = fields

    def get_calibration(self, model) -> int | None:
        made = getattr(model, "made_by_calibration", None)
        return made.pk if made is not None else None


class ReplaySerializer(serializers.Serializer):
    t = serializers.ListField(child=serializers.FloatField(), help_text="s from the step")
    measured = serializers.DictField(child=serializers.ListField(child=serializers.FloatField()))
    simulated = serializers.DictField(child=serializers.ListField(child=serializers.FloatField()))
    nrmse_y = serializers.FloatField(help_text="eq. 5: RMS of simulated - measured y / range")
    kpis_measured = serializers.DictField(child=serializers.FloatField(allow_null=True))
    kpis_simulated = serializers.DictField(child=serializers.FloatField(allow_null=True))
    disturbances = serializers.DictField(
        child=serializers.CharField(), help_text="FMU input -> trend point fed as measured"
    )


class ReplayRunningSerializer(serializers.Serializer):
    """A replay a worker still runs: ask again (Retry-After s)."""

    status = serializers.CharField(help_text='"running"')
    detail = serializers.CharField()
