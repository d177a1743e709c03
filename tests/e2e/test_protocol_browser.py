"""An acceptance protocol in a real browser (Debian's chromium through Playwright): the engineer
edits an assessment's criteria, runs it on a real worker, drafts the protocol, accepts it,
downloads the PDF (its text, extracted, shows the verdicts and the content hash), is refused an
edit of the signed protocol, amends it as version 2, and checks the PDF against the hash."""

from __future__ import annotations

import io
import os
from pathlib import Path

import pypdf
import pytest

from tests.e2e.test_browser import browser_page  # noqa: F401 - the fixture, found by name
from tests.webapp.harness import Worker, fopdt_config, purge_queue, wait_ended
from webapp.assessments.models import Assessment, Status
from webapp.protocols.models import Protocol

pytestmark = [pytest.mark.browser, pytest.mark.redis, pytest.mark.django_db(transaction=True)]

os.environ.setdefault("DJANGO_ALLOW_ASYNC_UNSAFE", "true")


def _config() -> dict:
    config = fopdt_config(2, name="Protocol FOPDT", evaluations=30)
    config["suggestion"] = {"holdout": {"n_points": 0}, "falsification": {"evaluations": 0}}
    config["acceptance"] = {}
    return config


def test_criteria_run_protocol_accept_pdf_refused_edit_and_amendment(
    django_db_setup,
    live_server,
    people_tx,
    browser_page,  # noqa: F811 - the fixture imported above
    tmp_path: Path,
):
    page = browser_page
    purge_queue()
    a = Assessment.objects.create(
        site=people_tx.site_a,
        name="Protocol FOPDT",
        config=_config(),
        created_by=people_tx.engineer,
    )
    worker = Worker(concurrency=1).start()
    try:
        page.goto(f"{live_server.url}/login/")
        page.fill("#id_username", "eng")
        page.fill("#id_password", "pw-eng-123")
        page.click("#login-submit")
        page.wait_for_url(f"{live_server.url}/")

        # the criteria: the settling time edited to at most 5 min
        page.goto(f"{live_server.url}/assessments/{a.pk}/")
        page.click("#acceptance-link")
        row = page.locator("#criteria-table tr[data-kpi='settling_time']")
        row.locator("input[name$='-threshold']").fill("5")
        row.locator("select[name$='-unit']").select_option("min")
        page.click("#criteria-save")
        page.wait_for_selector("text=Criteria saved.")
        assert a.criteria_set.acceptance["criteria"][0]["unit"] == "min"

        # a run on the worker
        page.goto(f"{live_server.url}/assessments/{a.pk}/")
        page.click("#run-again")
        done = wait_ended(a, timeout=240)
        assert done.status == Status.DONE, (done.error, worker.log()[-3000:])
        assert "statement" in done.summary["acceptance"]  # the web summary judged its runs

        # the protocol: drafted, its document, accepted
        page.goto(f"{live_server.url}/protocols/criteria/assessment/{a.pk}/")
        page.click("#protocol-new")
        page.wait_for_selector("#protocol-title")
        assert "Draft: not accepted" in page.inner_text("#protocol-status")
        frame = page.frame_locator("#protocol-frame")
        statement = frame.locator("#verdict-statement").first.inner_text()
        assert "The tested controller passes every criterion on" in statement
        assert "settling time <= 5 min" in frame.locator("body").inner_text()
        page.fill("#protocol-remarks", "Settling checked on site.")
        page.select_option("#protocol-result-choice", "accepted_with_remarks")
        page.click("#protocol-accept")
        page.wait_for_selector("text=accepted and signed")
        assert page.inner_text("#protocol-status").startswith("Signed: Accepted with remarks")
        content_sha256 = page.inner_text("#content-sha256").strip()
        assert len(content_sha256) == 64

        # the PDF: the verdicts and the hash in its text
        with page.expect_download() as info:
            page.click("#protocol-pdf")
        pdf_path = tmp_path / "protocol.pdf"
        info.value.save_as(pdf_path)
        reader = pypdf.PdfReader(io.BytesIO(pdf_path.read_bytes()))
        text = " ".join(p.extract_text() for p in reader.pages)
        flat = text.replace("\n", "")
        assert content_sha256 in flat
        assert "settling time <= 5 min" in text
        assert statement.split(";")[0] in text.replace("\n", " ")
        assert "Accepted with remarks" in text

        # an edit of the signed protocol is refused
        p = Protocol.objects.get(assessment=a)
        page.evaluate(
            """([url, token]) => { const f = document.createElement('form');
            f.method = 'post'; f.action = url;
            for (const [k, v] of [['csrfmiddlewaretoken', token], ['remarks', 'changed']]) {
              const i = document.createElement('input'); i.name = k; i.value = v; f.appendChild(i); }
            document.body.appendChild(f); f.submit(); }""",
            [
                f"/protocols/{p.pk}/edit/",
                page.locator("input[name=csrfmiddlewaretoken]").first.input_value(),
            ],
        )
        page.wait_for_selector("text=a signed protocol cannot be edited")
        p.refresh_from_db()
        assert p.remarks == "Settling checked on site."

        # the PDF checked against the hash, then an amendment
        page.set_input_files("#verify-file", str(pdf_path))
        page.click("#verify-submit")
        page.wait_for_selector("#verify-result")
        assert page.inner_text("#verify-result").startswith("The PDF matches version 1")
        page.click("#protocol-amend")
        page.wait_for_selector("text=amends version 1")
        assert "version 2" in page.inner_text("#protocol-title")
        v2 = Protocol.objects.get(previous=p)
        assert (v2.number, v2.version, v2.signed) == (p.number, 2, False)
    finally:
        worker.stop()
