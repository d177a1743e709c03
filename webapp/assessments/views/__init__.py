"""The pages of the web app, one module per concept; each view reads the request, calls the
module that holds the rule and renders. ``urls.py`` names them from here.

- ``lookups``: the assessment or site a page acts on, as the user may see it
- ``pages``: dashboard, progress, results, a scenario's figure, report, compare
- ``editing``: new and edit (the form of boxes, the JSON), the config schema
- ``actions``: start, resume, cancel, clone, re-run with the suggestion, delete
- ``downloads``: CSV, JSON and the HTML report
- ``uploads``: upload and show system models and measured series
"""

from webapp.assessments.views.actions import assessment_action
from webapp.assessments.views.downloads import (
    report_download,
    results_csv,
    results_json,
    scenario_timeseries_csv,
)
from webapp.assessments.views.editing import (
    assessment_edit,
    assessment_json,
    assessment_new,
    config_schema,
)
from webapp.assessments.views.pages import (
    assessment_detail,
    compare,
    dashboard,
    progress,
    report,
    scenario_figure,
)
from webapp.assessments.views.uploads import (
    series_detail,
    series_upload,
    system_model_detail,
    system_model_upload,
)

__all__ = [
    "assessment_action",
    "assessment_detail",
    "assessment_edit",
    "assessment_json",
    "assessment_new",
    "compare",
    "config_schema",
    "dashboard",
    "progress",
    "report",
    "report_download",
    "results_csv",
    "results_json",
    "scenario_figure",
    "scenario_timeseries_csv",
    "series_detail",
    "series_upload",
    "system_model_detail",
    "system_model_upload",
]
