"""A PDF of an HTML document, made by WeasyPrint (which needs Pango: the Makefile's
``system-packages`` installs it on Debian).

The document must be self-contained (inline CSS and SVG): no file or URL is fetched, so
rendering never reaches the network or the server's disk.
"""

from __future__ import annotations


def _no_fetch(url: str, *args, **kwargs):
    raise ValueError(f"the protocol fetches nothing ({url[:60]})")


def pdf_bytes(html: str) -> bytes:
    """The PDF of ``html`` (its pages as the document's @page rule sets them)."""
    # WeasyPrint's import (Pango through cffi) takes 0.9 s; only a protocol's PDF needs it, so
    # every web and worker process would pay it at start for nothing.
    import weasyprint

    return weasyprint.HTML(string=html, url_fetcher=_no_fetch).write_pdf()
