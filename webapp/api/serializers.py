"""API representations. Configs are validated by ``assessment.config.loading`` (via sources.validate,
which first refuses any file a config would name instead of an upload of its site)."""

from __future__ import annotations

from rest_framework import exceptions, serializers

from webapp.assessments import sources
from webapp.assessments.models import Assessment, ScenarioResult, SeriesFile, SystemModel
from webapp.integration import identity
from webapp.sites import access
from webapp.sites.models import Site


class SiteSerializer(serializers.ModelSerializer):
    role = serializers.SerializerMethodField()

    class Meta:
        model = Site
        fields = ["id", "name", "description", "role"]

    def get_role(self, site) -> str | None:
        return access.role_at(self.context["request"].user, site)


class SiteField(serializers.PrimaryKeyRelatedField):
    """A site of the requesting user; other sites look as if they did not exist."""

    def get_queryset(self):
        return access.sites_of(self.context["request"].user)


def require_engineer(user, site) -> None:
    if not access.can_edit(user, site):
        raise exceptions.PermissionDenied("only engineers of this site can do this")


#: What the API shows of every upload (UploadSerializer); ``file`` is written only.
UPLOAD_FIELDS = [
    "id",
    "site",
    "name",
    "description",
    "file",
    "original_filename",
    "sha256",
    "size_bytes",
    "created_at",
]
UPLOAD_READ_ONLY = ["original_filename", "sha256", "size_bytes", "created_at"]


class UploadSerializer(serializers.ModelSerializer):
    site = SiteField()
    file = serializers.FileField(write_only=True)


class SystemModelSerializer(UploadSerializer):
    inputs = serializers.SerializerMethodField()
    outputs = serializers.SerializerMethodField()
    parameters = serializers.SerializerMethodField()

    class Meta:
        model = SystemModel
        fields = UPLOAD_FIELDS + [
            "fmi_version",
            "model_name",
            "inputs",
            "outputs",
            "parameters",
            "warnings",
        ]
        read_only_fields = UPLOAD_READ_ONLY + ["fmi_version", "model_name", "warnings"]
        extra_kwargs = {"name": {"required": False}}

    def _variables(self, model, causalities) -> list[dict]:
        keys = ("name", "unit", "start", "description", "causality")
        return [
            {k: v.get(k) for k in keys}
            for v in model.model_info.get("variables", [])
            if v.get("causality") in causalities
        ]

    def get_inputs(self, model) -> list[dict]:
        return self._variables(model, ("input",))

    def get_outputs(self, model) -> list[dict]:
        return self._variables(model, ("output",))

    def get_parameters(self, model) -> list[dict]:
        return self._variables(model, ("parameter", "structuralParameter"))


class SeriesFileSerializer(UploadSerializer):
    """An uploaded measured series; a csv input function names it as ``"series": <id>``."""

    class Meta:
        model = SeriesFile
        fields = UPLOAD_FIELDS + ["columns", "n_rows"]
        read_only_fields = UPLOAD_READ_ONLY + ["columns", "n_rows"]
        extra_kwargs = {"name": {"required": False}}


class ProgressSerializer(serializers.Serializer):
    n_done = serializers.IntegerField()
    n_total = serializers.IntegerField()
    percent = serializers.FloatField()
    elapsed_s = serializers.FloatField(allow_null=True)
    time_left_s = serializers.FloatField(allow_null=True)


class AssessmentSerializer(serializers.ModelSerializer):
    """An assessment; ``config`` is the config as written (a uploaded model's FMU implicit)."""

    site = SiteField()
    system_model = serializers.PrimaryKeyRelatedField(
        queryset=SystemModel.objects.none(), allow_null=True, required=False
    )
    progress = serializers.SerializerMethodField()
    start = serializers.BooleanField(
        write_only=True, required=False, default=False, help_text="Start the run right away."
    )

    class Meta:
        model = Assessment
        fields = [
            "id",
            "site",
            "name",
            "system_model",
            "config",
            "status",
            "error",
            "progress",
            "n_scenarios",
            "parameter_names",
            "created_at",
            "queued_at",
            "started_at",
            "finished_at",
            "cloned_from",
            "start",
        ]
        read_only_fields = [
            "name",
            "status",
            "error",
            "n_scenarios",
            "parameter_names",
            "created_at",
            "queued_at",
            "started_at",
            "finished_at",
            "cloned_from",
        ]

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        request = self.context.get("request")
        if request is not None:
            self.fields["system_model"].queryset = access.visible(
                SystemModel.objects.all(), request.user
            )

    def get_progress(self, a) -> ProgressSerializer:
        counts = self.context.get("result_counts")
        n_done = counts.get(a.pk, 0) if counts is not None else None
        p = a.progress(n_done)
        return {k: p[k] for k in ("n_done", "n_total", "percent", "elapsed_s", "time_left_s")}

    def validate(self, attrs):
        user = self.context["request"].user
        site = attrs.get("site") or getattr(self.instance, "site", None)
        require_engineer(user, site)
        model = attrs.get("system_model", getattr(self.instance, "system_model", None))
        if model is not None and model.site_id != site.pk:
            raise serializers.ValidationError(
                {"system_model": "this system model belongs to another site"}
            )
        config = attrs.get("config", getattr(self.instance, "config", None))
        if not isinstance(config, dict):
            raise serializers.ValidationError(
                {"config": [{"pointer": "", "message": "a config must be a JSON object"}]}
            )
        issues = sources.validate(config, site_id=site.pk, system_model=model)
        if issues:
            raise serializers.ValidationError({"config": [i.to_dict() for i in issues]})
        attrs["name"] = str(config.get("name") or "Assessment")[:200]
        return attrs

    def create(self, validated_data):
        validated_data.pop("start", None)
        return super().create(validated_data)

    def update(self, instance, validated_data):
        validated_data.pop("start", None)
        return super().update(instance, validated_data)


class AssessmentListSerializer(AssessmentSerializer):
    class Meta(AssessmentSerializer.Meta):
        fields = [f for f in AssessmentSerializer.Meta.fields if f not in ("config", "start")]


class AssessmentDetailSerializer(AssessmentSerializer):
    summary = serializers.JSONField(read_only=True)
    loop = serializers.SerializerMethodField()

    class Meta(AssessmentSerializer.Meta):
        fields = AssessmentSerializer.Meta.fields + ["summary", "loop"]

    def get_loop(self, a) -> dict | None:
        """The loop it belongs to by its identity (``integration.identity``), or null."""
        return identity.of_assessment(a)


class ScenarioSerializer(serializers.ModelSerializer):
    """One scenario: its parameters, status (ok, infeasible, failed) and reason, eta (null
    where it does not count), KPIs and the optimal PID."""

    status = serializers.SerializerMethodField()
    feasible = serializers.SerializerMethodField()
    reason = serializers.SerializerMethodField()
    eta = serializers.SerializerMethodField()

    class Meta:
        model = ScenarioResult
        fields = [
            "index",
            "parameters",
            "status",
            "feasible",
            "reason",
            "error",
            "warnings",
            "eta",
            "kpi_tested",
            "kpi_reference",
            "reference",
            "duration_s",
        ]

    def get_status(self, row) -> str:
        return row.outcome.status

    def get_feasible(self, row) -> bool | None:
        return row.outcome.feasible

    def get_reason(self, row) -> str:
        return row.outcome.reason

    def get_eta(self, row) -> float | None:
        return row.eta if row.outcome.counted else None


class TableSerializer(serializers.Serializer):
    columns = serializers.ListField(child=serializers.CharField())
    rows = serializers.ListField(child=serializers.ListField())
