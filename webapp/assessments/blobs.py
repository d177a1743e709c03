"""Uploaded files in the database, content-addressed by sha256, cached on each host.

A worker needs nothing from the web host's disk: the bytes of an uploaded FMU are stored in the
database (StoredFile) when it is uploaded, and a worker that needs them writes them once into
its own cache (``$LOOPCHECK_CACHE_DIR/uploads/<sha256>.fmu``, checked against the hash, renamed
into place atomically), so any number of worker hosts share only the database and Redis. An
FMU is run under the name it was uploaded with (``uploads/<sha256>/<file name>``, a link to that
copy), so that the engine's messages name the user's file, never the cache's.
"""

from __future__ import annotations

import copy
import hashlib
import os
import re
import shutil
import tempfile
from pathlib import Path

from django.core.files import File

from assessment.environment import cache_dir
from webapp.assessments.models import SeriesFile, StoredFile
from webapp.assessments.signalrefs import series_id, signal_specs


def store(sha256: str, path: Path) -> None:
    """Keep the file at ``path`` (whose content hashes to ``sha256``) in the database."""
    if StoredFile.objects.filter(pk=sha256).exists():
        return
    data = Path(path).read_bytes()
    StoredFile.objects.get_or_create(
        sha256=sha256, defaults={"size_bytes": len(data), "data": data}
    )


def keep(record, path: Path, sha256: str, *, suffix: str):
    """Save ``record`` (a model with a ``file`` field) with the file at ``path`` as
    ``<sha256><suffix>`` in media storage, and the bytes in the database too (other hosts read
    them there); the record."""
    with open(path, "rb") as fh:
        record.file.save(f"{sha256}{suffix}", File(fh), save=False)
    record.save()
    store(sha256, path)
    return record


def _cache_dir() -> Path:
    folder = cache_dir() / "uploads"
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def local_path(sha256: str, *, suffix: str = ".fmu") -> Path | None:
    """This host's copy of a stored file, fetched from the database at first use (None when
    the database does not hold it)."""
    target = _cache_dir() / f"{sha256}{suffix}"
    if target.is_file():
        return target
    row = StoredFile.objects.filter(pk=sha256).first()
    if row is None:
        return None
    data = bytes(row.data)
    if hashlib.sha256(data).hexdigest() != sha256:
        raise ValueError(f"the stored file {sha256} does not match its hash")
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=".fetch-")
    with os.fdopen(fd, "wb") as fh:
        fh.write(data)
    os.replace(tmp, target)  # a reader sees the whole file or none
    return target


def file_path(upload, *, suffix: str) -> str:
    """Where this host reads an upload (an FMU, a series): its cached copy, else the media
    file."""
    local = local_path(upload.sha256, suffix=suffix)
    return str(local) if local is not None else upload.file.path


def fmu_path(system_model) -> str:
    """Where this host reads an uploaded model's FMU, under the name it was uploaded with."""
    return named_path(system_model, suffix=".fmu")


def upload_name(original: str, *, suffix: str) -> str:
    """The uploaded file's own name as a safe file name ending with ``suffix``."""
    name = re.sub(r"[^\w.() -]", "_", Path(original.replace("\\", "/")).name).strip(" .")
    if not name:
        name = "model"
    return name if name.lower().endswith(suffix) else f"{name}{suffix}"


def named_path(upload, *, suffix: str) -> str:
    """This host's copy of an upload under the name the user gave it (a hard link to the copy
    by hash, or a copy where links cannot be made)."""
    source = Path(file_path(upload, suffix=suffix))
    target = _cache_dir() / upload.sha256 / upload_name(upload.original_filename, suffix=suffix)
    if target.is_file():
        return str(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=".name-")
    os.close(fd)
    os.unlink(tmp)
    try:
        os.link(source, tmp)
    except OSError:
        shutil.copyfile(source, tmp)
    os.replace(tmp, target)  # a reader sees the whole file or none
    return str(target)


def localize(config: dict, assessment) -> dict:
    """``config`` (a resolved config) with its uploaded FMU and series at this host's paths."""
    out = copy.deepcopy(config)
    if assessment.system_model_id and isinstance(out.get("system"), dict):
        out["system"]["fmu"] = fmu_path(assessment.system_model)
    for _, spec in signal_specs(out):
        sid = series_id(spec)
        if sid is None:
            continue
        series = SeriesFile.objects.filter(pk=sid, site_id=assessment.site_id).first()
        if series is not None:
            spec["file"] = file_path(series, suffix=".csv")
    return out
