"""LiveSession and ScenarioPart, moved here from the assessments app: the models only (their
tables, created by ``assessments.0002_live_sessions``, keep their names and rows), and their
content types follow them so that permissions and admin history stay attached."""

import django.db.models.deletion
import django.utils.timezone
from django.db import migrations, models

MOVED = ["livesession", "scenariopart"]


def move_content_types(apps, schema_editor, source="assessments", target="live"):
    ContentType = apps.get_model("contenttypes", "ContentType")
    there = set(
        ContentType.objects.filter(app_label=target, model__in=MOVED).values_list(
            "model", flat=True
        )
    )
    ContentType.objects.filter(app_label=source, model__in=MOVED).exclude(model__in=there).update(
        app_label=target
    )


def move_content_types_back(apps, schema_editor):
    move_content_types(apps, schema_editor, source="live", target="assessments")


class Migration(migrations.Migration):
    initial = True

    dependencies = [
        ("assessments", "0008_move_live_out"),
        ("contenttypes", "0002_remove_content_type_name"),
    ]

    operations = [
        migrations.SeparateDatabaseAndState(
            state_operations=[
                migrations.CreateModel(
                    name="LiveSession",
                    fields=[
                        (
                            "id",
                            models.BigAutoField(
                                auto_created=True,
                                primary_key=True,
                                serialize=False,
                                verbose_name="ID",
                            ),
                        ),
                        ("index", models.PositiveIntegerField(help_text="The scenario index.")),
                        ("token", models.CharField(max_length=64, unique=True)),
                        (
                            "state",
                            models.CharField(
                                choices=[
                                    ("queued", "Queued"),
                                    ("waiting", "Waiting for the controller"),
                                    ("running", "Running"),
                                    ("done", "Done"),
                                    ("timed_out", "Timed out"),
                                    ("failed", "Failed"),
                                    ("cancelled", "Cancelled"),
                                ],
                                default="queued",
                                max_length=16,
                            ),
                        ),
                        ("attempt", models.PositiveIntegerField(default=1)),
                        (
                            "step",
                            models.PositiveIntegerField(default=0, help_text="Exchanges finished."),
                        ),
                        (
                            "n_steps",
                            models.PositiveIntegerField(
                                default=0, help_text="Exchanges of the whole run."
                            ),
                        ),
                        ("error", models.JSONField(blank=True, null=True)),
                        (
                            "info",
                            models.JSONField(
                                blank=True, help_text="assessment.loop.live.SessionInfo.", null=True
                            ),
                        ),
                        (
                            "trajectory",
                            models.BinaryField(
                                blank=True,
                                help_text="zlib JSON rows [step, t, y, r, u, z] finished so far.",
                                null=True,
                            ),
                        ),
                        ("created_at", models.DateTimeField(auto_now_add=True)),
                        ("started_at", models.DateTimeField(blank=True, null=True)),
                        ("finished_at", models.DateTimeField(blank=True, null=True)),
                        (
                            "assessment",
                            models.ForeignKey(
                                on_delete=django.db.models.deletion.CASCADE,
                                related_name="live_sessions",
                                to="assessments.assessment",
                            ),
                        ),
                    ],
                    options={
                        "db_table": "assessments_livesession",
                        "ordering": ["assessment_id", "index"],
                        "constraints": [
                            models.UniqueConstraint(
                                fields=("assessment", "index"), name="one_session_per_scenario"
                            )
                        ],
                    },
                ),
                migrations.CreateModel(
                    name="ScenarioPart",
                    fields=[
                        (
                            "id",
                            models.BigAutoField(
                                auto_created=True,
                                primary_key=True,
                                serialize=False,
                                verbose_name="ID",
                            ),
                        ),
                        ("index", models.PositiveIntegerField()),
                        ("kind", models.CharField(max_length=10)),
                        ("data", models.BinaryField(help_text="zlib JSON of the pipeline's part.")),
                        ("created_at", models.DateTimeField(default=django.utils.timezone.now)),
                        (
                            "assessment",
                            models.ForeignKey(
                                on_delete=django.db.models.deletion.CASCADE,
                                related_name="parts",
                                to="assessments.assessment",
                            ),
                        ),
                    ],
                    options={
                        "db_table": "assessments_scenariopart",
                        "constraints": [
                            models.UniqueConstraint(
                                fields=("assessment", "index", "kind"),
                                name="one_part_per_scenario_and_kind",
                            )
                        ],
                    },
                ),
            ],
            database_operations=[],
        ),
        migrations.RunPython(move_content_types, move_content_types_back),
    ]
