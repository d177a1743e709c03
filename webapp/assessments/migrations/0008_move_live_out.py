"""LiveSession and ScenarioPart belong to the live app from here on (``live.0001_initial``):
this app forgets them, and their tables stay as they are, rows included."""

from django.db import migrations


class Migration(migrations.Migration):
    dependencies = [
        ("assessments", "0007_scenario_infeasible_reason"),
    ]

    operations = [
        migrations.SeparateDatabaseAndState(
            state_operations=[
                migrations.DeleteModel(name="LiveSession"),
                migrations.DeleteModel(name="ScenarioPart"),
            ],
            database_operations=[],
        ),
    ]
