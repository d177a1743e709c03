"""Checks an upload before it is stored. An FMU: size, a zip that unpacks safely, a model
description that parses, and a binary for this platform (the binary is never loaded). A
measured series: size, and a csv file with a header row within the engine's reading bounds.
"""

from __future__ import annotations

import hashlib
import os
import stat
import tempfile
import zipfile
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from assessment.doe.signals import CsvInfo, describe_csv
from assessment.errors import ConfigError, FmuError, LoopcheckError

#: Defaults; the settings may override them (MAX_UPLOAD_BYTES).
MAX_UNCOMPRESSED_BYTES = 2 * 1024**3
MAX_RATIO = 200.0  # uncompressed / compressed, per member larger than RATIO_FLOOR
RATIO_FLOOR = 1024**2
MAX_MEMBERS = 20000
_CHUNK = 1 << 20


class UploadError(LoopcheckError):
    """An uploaded file that is refused; the message says why."""

    code = "upload_invalid"


@dataclass(frozen=True)
class CheckedFmu:
    """An FMU that passed the checks: where the checked copy lies and what it holds."""

    path: Path
    sha256: str
    size_bytes: int
    info: dict
    warnings: list[str] = field(default_factory=list)


def binary_folder(fmi_version: str) -> str:
    """The binaries/ folder name this machine's platform uses for an FMI version."""
    # Imported when first used: the FMU layer (fmpy, assessment.fmi.fmu) adds about 270 ms to the
    # web process's start (measured after the URLs load); only an upload's check needs it.
    import fmpy

    return fmpy.platform_tuple if fmi_version.startswith("3") else fmpy.platform


def library_extension() -> str:
    import fmpy  # when first used, as in binary_folder

    return fmpy.sharedLibraryExtension


def receive(
    chunks, *, max_bytes: int, folder: str | os.PathLike | None = None, suffix: str = ".fmu"
) -> tuple[Path, str, int]:
    """Write the upload's byte chunks to a temporary file; (path, sha256, size).

    Stops with UploadError as soon as more than ``max_bytes`` arrived.
    """
    digest = hashlib.sha256()
    size = 0
    fd, name = tempfile.mkstemp(suffix=suffix, dir=folder)
    try:
        with os.fdopen(fd, "wb") as out:
            for chunk in chunks:
                size += len(chunk)
                if size > max_bytes:
                    raise _too_large(max_bytes)
                digest.update(chunk)
                out.write(chunk)
    except BaseException:
        os.unlink(name)
        raise
    return Path(name), digest.hexdigest(), size


@dataclass(frozen=True)
class Received:
    """An upload written to a temporary file: where, its sha256, size (bytes) and the last part
    of the name the client gave it (kept for display, never used as a path)."""

    path: Path
    sha256: str
    size_bytes: int
    filename: str


@contextmanager
def received(
    uploaded, *, max_bytes: int, folder: Path, suffix: str, default_name: str
) -> Iterator[Received]:
    """An uploaded file (``chunks()``, ``size``, ``name``) in a temporary file below ``folder``,
    removed again on leaving; UploadError when it is larger than ``max_bytes``."""
    if uploaded.size is not None and uploaded.size > max_bytes:
        raise _too_large(max_bytes)
    folder.mkdir(parents=True, exist_ok=True)
    path, sha, size = receive(uploaded.chunks(), max_bytes=max_bytes, folder=folder, suffix=suffix)
    filename = (uploaded.name or "").replace("\\", "/").rsplit("/", 1)[-1][:255] or default_name
    try:
        yield Received(path=path, sha256=sha, size_bytes=size, filename=filename)
    finally:
        path.unlink(missing_ok=True)


def _too_large(max_bytes: int) -> UploadError:
    return UploadError(
        f"the file is larger than the upload limit of {max_bytes / 1024**2:g} MB",
        code="upload_too_large",
    )


def check_archive(
    path: Path,
    *,
    max_uncompressed: int | None = None,
    max_ratio: float | None = None,
    max_members: int | None = None,
) -> list[str]:
    """Refuse a zip that would not unpack safely; returns the member names.

    Rejected: not a zip; too many members; absolute paths, drive letters, backslashes, '..'
    components or symbolic links; encrypted members; more than ``max_uncompressed`` bytes in
    total or a member that inflates more than ``max_ratio`` times. The sizes are measured by
    inflating every member (headers can lie), with the CRC checked on the way. Limits left
    None take the module's defaults.
    """
    max_uncompressed = MAX_UNCOMPRESSED_BYTES if max_uncompressed is None else max_uncompressed
    max_ratio = MAX_RATIO if max_ratio is None else max_ratio
    max_members = MAX_MEMBERS if max_members is None else max_members
    with _open_zip(path) as archive:
        members = archive.infolist()
        if len(members) > max_members:
            raise UploadError(
                f"the archive has {len(members)} files, more than {max_members}",
                code="upload_unsafe",
            )
        for info in members:
            _check_name(info)
        total = 0
        for info in members:
            if not info.is_dir():
                total = _inflate(archive, info, total, max_uncompressed, max_ratio)
        return [m.filename for m in members]


def _open_zip(path: Path) -> zipfile.ZipFile:
    if not zipfile.is_zipfile(path):
        raise UploadError(
            "not an FMU: an FMU is a zip archive and this file is not one", code="upload_not_zip"
        )
    try:
        return zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise UploadError(
            f"the zip archive cannot be opened ({exc})", code="upload_not_zip"
        ) from None


def _inflate(
    archive: zipfile.ZipFile,
    info: zipfile.ZipInfo,
    total: int,
    max_uncompressed: int,
    max_ratio: float,
) -> int:
    """Inflate one member (its CRC checked on the way) without keeping it; returns ``total``
    (bytes of the members before it) plus its size. UploadError as soon as the archive
    passes ``max_uncompressed`` or the member inflates more than ``max_ratio`` times."""
    member_bytes = 0
    try:
        with archive.open(info) as src:
            while chunk := src.read(_CHUNK):
                member_bytes += len(chunk)
                total += len(chunk)
                if total > max_uncompressed:
                    raise UploadError(
                        f"the archive unpacks to more than {max_uncompressed / 1024**2:.0f} MB",
                        code="upload_unsafe",
                    )
                if member_bytes > RATIO_FLOOR and member_bytes > max_ratio * max(
                    1, info.compress_size
                ):
                    raise UploadError(
                        f"'{info.filename}' inflates more than {max_ratio:.0f} times: "
                        "refused as a zip bomb",
                        code="upload_unsafe",
                    )
    except (zipfile.BadZipFile, EOFError, zlib.error) as exc:
        raise UploadError(
            f"'{info.filename}' in the archive is corrupt ({exc})", code="upload_not_zip"
        ) from None
    except NotImplementedError as exc:
        raise UploadError(f"'{info.filename}': {exc}", code="upload_not_zip") from None
    return total


def _check_name(info: zipfile.ZipInfo) -> None:
    name = info.filename
    unsafe = (
        name.startswith(("/", "\\"))
        or "\\" in name
        or (len(name) > 1 and name[1] == ":")
        or any(part == ".." for part in PurePosixPath(name).parts)
    )
    if unsafe:
        raise UploadError(
            f"the archive holds a path outside its folder: '{name}'", code="upload_unsafe"
        )
    mode = info.external_attr >> 16
    if stat.S_ISLNK(mode):
        raise UploadError(f"the archive holds a symbolic link: '{name}'", code="upload_unsafe")
    if info.flag_bits & 0x1:
        raise UploadError(f"'{name}' is encrypted", code="upload_unsafe")


def check_fmu(path: Path, *, sha256: str, size_bytes: int, **limits) -> CheckedFmu:
    """Every check of an FMU file already on disk; raises UploadError with the first problem."""
    from assessment.fmi.fmu_description import (
        describe_model,  # when first used, as fmpy in binary_folder
    )

    names = check_archive(path, **limits)
    try:
        info = describe_model(path)
    except FmuError as exc:
        raise UploadError(exc.message.replace(path.name + ": ", ""), code=exc.code) from None
    folder = binary_folder(info.fmi_version)
    ext = library_extension()
    binaries = [n for n in names if n.startswith(f"binaries/{folder}/") and n.endswith(ext)]
    if not binaries:
        found = ", ".join(info.platforms) or "none"
        raise UploadError(
            f"no binary for this platform: binaries/{folder}/*{ext} is missing (platforms in the "
            f"FMU: {found}); export the FMU for {folder}",
            code="upload_no_binary",
        )
    warnings = list(info.warnings)
    identifiers = {i for i in (info.model_identifier_cs, info.model_identifier_me) if i}
    stems = {PurePosixPath(b).name[: -len(ext)] for b in binaries}
    if identifiers and not identifiers & stems:
        warnings.append(
            f"the binary is named {', '.join(sorted(stems))}, not after the model identifier "
            f"{', '.join(sorted(identifiers))}"
        )
    return CheckedFmu(
        path=path, sha256=sha256, size_bytes=size_bytes, info=info.to_dict(), warnings=warnings
    )


def check_series(path: Path, *, name: str) -> CsvInfo:
    """The header and row count of an uploaded csv series (``name``: the uploaded file's name,
    for messages); raises UploadError when it cannot be a series."""
    try:
        return describe_csv(path, name=name)
    except ConfigError as exc:
        raise UploadError(exc.issues[0].message, code="upload_not_csv") from None
