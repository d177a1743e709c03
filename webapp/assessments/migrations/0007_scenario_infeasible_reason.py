from django.db import migrations, models


class Migration(migrations.Migration):
    dependencies = [
        ("assessments", "0006_stored_files"),
    ]

    operations = [
        migrations.AddField(
            model_name="scenarioresult",
            name="infeasible_reason",
            field=models.TextField(
                blank=True, default="", help_text="Why no controller can reach the setpoints."
            ),
        ),
        migrations.AlterField(
            model_name="scenarioresult",
            name="start",
            field=models.JSONField(
                blank=True,
                help_text="The steady point the window starts from: u, y, r.",
                null=True,
            ),
        ),
    ]
