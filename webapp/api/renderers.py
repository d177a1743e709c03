"""CSV next to JSON for tables: a response body {"columns": [...], "rows": [[...], ...]}."""

from rest_framework.renderers import BaseRenderer

from webapp.assessments.results import to_csv


class CsvRenderer(BaseRenderer):
    media_type = "text/csv"
    format = "csv"
    charset = "utf-8"

    def render(self, data, accepted_media_type=None, renderer_context=None):
        if isinstance(data, dict) and "columns" in data and "rows" in data:
            return to_csv(data["columns"], data["rows"]).encode()
        if isinstance(data, dict):  # an error body
            return to_csv(list(data), [[str(v) for v in data.values()]]).encode()
        return b""
