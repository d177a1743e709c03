"""Bounded unpacking of an FMU (a zip archive): a zip bomb is refused, not written to disk.

The sizes are counted while inflating (a member's header can lie about its size), so at most
``max_bytes`` are ever written. Limits: $LOOPCHECK_FMU_MAX_UNPACKED_MB (default 2048 MB in
total), a member inflating more than 200 times its compressed size once past 1 MB, and 20,000
members at most.
"""

from __future__ import annotations

import zipfile
import zlib
from pathlib import Path, PurePosixPath

from assessment import environment
from assessment.errors import FmuError

MAX_RATIO = 200.0
RATIO_FLOOR = 1 << 20
MAX_MEMBERS = 20000
_CHUNK = 1 << 20


def max_unpacked_bytes() -> int:
    """$LOOPCHECK_FMU_MAX_UNPACKED_MB in bytes (default 2048 MB)."""
    return environment.fmu_max_unpacked_bytes()


def _safe_name(archive: Path, name: str) -> PurePosixPath:
    parts = PurePosixPath(name)
    drive = bool(parts.parts) and ":" in parts.parts[0]
    if name.startswith("/") or "\\" in name or ".." in parts.parts or drive:
        raise FmuError(
            f"{archive.name}: the archive holds an unsafe path '{name}'", code="fmu_not_zip"
        )
    return parts


def extract(
    archive: Path,
    target: Path,
    *,
    max_bytes: int | None = None,
    max_ratio: float = MAX_RATIO,
    max_members: int = MAX_MEMBERS,
) -> None:
    """Unpack ``archive`` into the folder ``target`` (made if missing), writing at most
    ``max_bytes`` (default :func:`max_unpacked_bytes`). Raises FmuError (code fmu_unsafe)
    for a zip bomb, fmu_not_zip for unsafe paths or a corrupt member; ``target`` may then hold
    part of the archive (the caller unpacks into a temporary folder)."""
    limit = max_unpacked_bytes() if max_bytes is None else max_bytes
    with zipfile.ZipFile(archive) as zf:
        members = zf.infolist()
        if len(members) > max_members:
            raise FmuError(
                f"{archive.name}: the archive has {len(members)} files, more than {max_members}",
                code="fmu_unsafe",
            )
        names = [_safe_name(archive, m.filename) for m in members]
        total = 0
        for info, name in zip(members, names, strict=True):
            dest = target.joinpath(*name.parts)
            if info.is_dir():
                dest.mkdir(parents=True, exist_ok=True)
                continue
            dest.parent.mkdir(parents=True, exist_ok=True)
            written = 0
            try:
                with zf.open(info) as src, open(dest, "wb") as out:
                    while chunk := src.read(_CHUNK):
                        written += len(chunk)
                        total += len(chunk)
                        if total > limit:
                            raise FmuError(
                                f"{archive.name}: the archive unpacks to more than "
                                f"{limit / 2**20:.0f} MB: refused",
                                code="fmu_unsafe",
                            )
                        if written > RATIO_FLOOR and written > max_ratio * max(
                            1, info.compress_size
                        ):
                            raise FmuError(
                                f"{archive.name}: '{info.filename}' inflates more than "
                                f"{max_ratio:.0f} times: refused as a zip bomb",
                                code="fmu_unsafe",
                            )
                        out.write(chunk)
            except (zipfile.BadZipFile, EOFError, zlib.error, NotImplementedError) as exc:
                raise FmuError(
                    f"{archive.name}: '{info.filename}' cannot be unpacked ({exc})",
                    code="fmu_not_zip",
                ) from None
