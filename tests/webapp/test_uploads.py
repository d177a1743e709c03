"""An uploaded FMU is checked before it is stored: size, safe zip, model description, binary."""

from __future__ import annotations

import ctypes
import io
import re
import stat
import zipfile

import pytest
from django.core.files.uploadedfile import SimpleUploadedFile
from django.test import Client

from tests.webapp.harness import fmu_bytes
from webapp.assessments.models import SystemModel


def rebuilt(*, drop=(), add=(), replace=None) -> bytes:
    """The FOPDT FMU with members dropped, added ((ZipInfo|name, data)) or replaced."""
    src = zipfile.ZipFile(io.BytesIO(fmu_bytes()))
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            if any(info.filename.startswith(d) for d in drop):
                continue
            data = src.read(info)
            if replace and info.filename in replace:
                data = replace[info.filename]
            dst.writestr(info, data)
        for name, data in add:
            dst.writestr(name, data)
    return out.getvalue()


def symlink_member() -> zipfile.ZipInfo:
    info = zipfile.ZipInfo("resources/link")
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info


@pytest.fixture
def upload(people):
    c = Client()
    c.force_login(people.engineer)

    def send(data: bytes, name: str = "model.fmu"):
        return c.post(
            "/models/upload/",
            {"site": people.site_a.pk, "name": "m", "file": SimpleUploadedFile(name, data)},
        )

    return send


def test_a_good_fmu_is_stored_with_its_variables(upload, people):
    response = upload(fmu_bytes(), name="../../etc/evil name.fmu")
    assert response.status_code == 302
    model = SystemModel.objects.get(site=people.site_a)
    assert model.model_info["outputs"] == ["y"] and set(model.model_info["inputs"]) == {"u", "d"}
    assert model.fmi_version == "2.0"
    # The stored file is named by its hash, never by the name the user sent.
    assert re.fullmatch(
        rf"fmus/site-{people.site_a.pk}/{model.sha256}(_\w+)?\.fmu", model.file.name
    )
    assert model.original_filename == "evil name.fmu"
    assert open(model.file.path, "rb").read() == fmu_bytes()


@pytest.mark.parametrize(
    "data, words",
    [
        (b"not a zip at all", "this file is not one"),
        (lambda: rebuilt(add=[("../outside.txt", b"x")]), "outside its folder"),
        (lambda: rebuilt(add=[("/abs/path.txt", b"x")]), "outside its folder"),
        (lambda: rebuilt(add=[("binaries\\win64\\x.dll", b"x")]), "outside its folder"),
        (lambda: rebuilt(add=[(symlink_member(), b"/etc/passwd")]), "symbolic link"),
        (lambda: rebuilt(add=[("resources/zeros.bin", b"\0" * (8 * 1024 * 1024))]), "zip bomb"),
        (lambda: rebuilt(drop=["modelDescription.xml"]), "modelDescription.xml"),
        (
            lambda: rebuilt(replace={"modelDescription.xml": b"<fmiModelDescription"}),
            "cannot be read",
        ),
        (lambda: rebuilt(drop=["binaries/"]), "no binary for this platform"),
    ],
    ids=[
        "not-zip",
        "dotdot",
        "absolute",
        "backslash",
        "symlink",
        "bomb",
        "no-md",
        "bad-md",
        "no-binary",
    ],
)
def test_bad_uploads_are_refused_with_the_reason(upload, people, data, words):
    response = upload(data() if callable(data) else data)
    assert response.status_code == 200
    page = response.content.decode()
    assert words in page, page[page.find("has-error") - 200 : page.find("has-error") + 800]
    assert not SystemModel.objects.exists()


def test_total_uncompressed_size_is_limited(upload, people, monkeypatch):
    from webapp.assessments import uploads

    monkeypatch.setattr(uploads, "MAX_UNCOMPRESSED_BYTES", 1024 * 1024)
    data = rebuilt(add=[(f"resources/r{i}.bin", bytes(range(256)) * 1024) for i in range(6)])
    page = upload(data).content.decode()
    assert "unpacks to more than 1 MB" in page
    assert not SystemModel.objects.exists()


def test_the_size_limit_applies_before_anything_is_read(upload, settings):
    settings.MAX_UPLOAD_BYTES = 10 * 1024
    page = upload(fmu_bytes()).content.decode()
    assert "larger than the upload limit" in page
    assert not SystemModel.objects.exists()


def test_the_api_refuses_with_a_code(people):
    from rest_framework.authtoken.models import Token
    from rest_framework.test import APIClient

    api = APIClient()
    api.credentials(HTTP_AUTHORIZATION=f"Token {Token.objects.create(user=people.engineer).key}")
    response = api.post(
        "/api/system-models/",
        {
            "site": people.site_a.pk,
            "file": SimpleUploadedFile("m.fmu", rebuilt(drop=["binaries/"])),
        },
        format="multipart",
    )
    assert response.status_code == 400
    assert response.json()["code"] == "upload_no_binary"


def test_the_web_process_never_loads_the_binary(upload, people, monkeypatch):
    """Uploading, describing and offering a model loads no shared library at all."""
    loaded = []
    original = ctypes.CDLL.__init__

    def spy(self, name, *args, **kwargs):
        loaded.append(str(name))
        original(self, name, *args, **kwargs)

    monkeypatch.setattr(ctypes.CDLL, "__init__", spy)
    upload(fmu_bytes())
    model = SystemModel.objects.get()
    c = Client()
    c.force_login(people.engineer)
    assert c.get(f"/models/{model.pk}/").status_code == 200
    assert (
        c.get(f"/assessments/new/?site={people.site_a.pk}&system=model:{model.pk}").status_code
        == 200
    )
    assert not [name for name in loaded if name.endswith(".so")]
    # The spy does see a load (so the check above could fail):
    ctypes.CDLL(None)
    assert loaded[-1] == "None"
