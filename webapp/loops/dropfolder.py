"""The drop folder: trend CSVs a BMS exports into a folder per site are attached to their loops.

Under the watched root each site has a folder named as the site (``ROOT/Site A/``; a ``/`` in
the name is a ``-``). A CSV dropped there belongs to the loop whose name its file name starts
with (compared without case; the longest name wins, and the name is followed by the end of the
stem or by a space, ``_``, ``-`` or ``.``: ``AHU-1 heater_2026-10-25.csv`` is loop ``AHU-1
heater``). Its health figures are taken here, in the watcher's own process, so a file that
cannot be read by the loop's points is refused like an upload in the pages. Each file's outcome
is reported: moved to ``imported/`` (with the time of import in front of its name), or to
``failed/`` with ``<file>.error.txt`` saying why (no such loop, unreadable, too large, already
attached). A file changed in the last ``settle`` seconds may still be being written: it waits for
the next scan.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from django.core.files import File

from webapp.assessments.uploads import UploadError
from webapp.loops import watching
from webapp.loops.models import Loop, LoopTrend
from webapp.sites.models import Site

IMPORTED, FAILED = "imported", "failed"
#: Seconds a file must stand unchanged before it is taken.
SETTLE_S = 5.0
_SEPARATORS = " _-."


@dataclass(frozen=True)
class Outcome:
    """What became of one file: attached to ``loop`` as LoopTrend ``trend``, or ``error``."""

    site: str
    file: str
    loop: str | None = None
    trend: int | None = None
    error: str | None = None

    def line(self) -> str:
        if self.error:
            return f"failed: {self.site}/{self.file}: {self.error}"
        return f"imported: {self.site}/{self.file} -> loop {self.loop} (trend {self.trend})"


def folder_name(site: Site) -> str:
    """The name of a site's folder under the root."""
    return site.name.replace("/", "-").strip()


def site_folders(root: Path, *, make: bool = False) -> tuple[list[tuple[Site, Path]], list[str]]:
    """(site, its folder) of every site whose folder is there (``make``: made if missing), and
    the folders under the root that name no site."""
    root.mkdir(parents=True, exist_ok=True)
    sites = {folder_name(s).casefold(): s for s in Site.objects.all()}
    if make:
        for s in sites.values():
            (root / folder_name(s)).mkdir(exist_ok=True)
    found, strangers = [], []
    for folder in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        site = sites.get(folder.name.casefold())
        if site is None:
            strangers.append(folder.name)
        else:
            found.append((site, folder))
    return found, strangers


def loop_of(loops: list[Loop], stem: str) -> Loop | None:
    """The loop whose name the file's stem starts with (see the module's docstring)."""
    key = stem.casefold()
    best = None
    for loop in loops:
        name = loop.name.casefold()
        rest = key[len(name) :]
        if key.startswith(name) and (not rest or rest[0] in _SEPARATORS):
            if best is None or len(loop.name) > len(best.name):
                best = loop
    return best


def _waiting(folder: Path, settle: float, now: float) -> list[Path]:
    """The CSVs in ``folder`` that stood unchanged for ``settle`` s, oldest first."""
    files = [
        p
        for p in folder.iterdir()
        if p.is_file() and p.suffix.casefold() == ".csv" and not p.name.startswith(".")
    ]
    ready = [p for p in files if now - p.stat().st_mtime >= settle]
    return sorted(ready, key=lambda p: (p.stat().st_mtime, p.name))


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _move(path: Path, to: str, stamp: str) -> Path:
    target = path.parent / to
    target.mkdir(exist_ok=True)
    moved = target / f"{stamp}-{path.name}"
    path.replace(moved)
    return moved


def take(site: Site, loops: list[Loop], path: Path, stamp: str) -> Outcome:
    """Attach the dropped file ``path`` to its loop of ``site``; the file is moved to
    ``imported/`` or ``failed/`` (with its reason beside it)."""
    label = folder_name(site)
    loop = loop_of(loops, path.stem)
    error, row = None, None
    if loop is None:
        names = ", ".join(sorted(lp.name for lp in loops)) or "none yet"
        error = f"no loop of {site.name} whose name the file's name starts with (loops: {names})"
    elif earlier := LoopTrend.objects.filter(loop=loop, sha256=_sha256(path)).first():
        error = f"already attached to {loop.name} as {earlier.name}"
    else:
        try:
            with path.open("rb") as fh:
                row = watching.attach_upload(loop, File(fh, name=path.name), None, now=True)
        except UploadError as exc:
            error = exc.message
    if error:
        moved = _move(path, FAILED, stamp)
        moved.with_name(moved.name + ".error.txt").write_text(error + "\n", encoding="utf-8")
        return Outcome(label, path.name, loop.name if loop else None, None, error)
    _move(path, IMPORTED, stamp)
    return Outcome(label, path.name, loop.name, row.pk)


def scan(root: Path, *, settle: float = SETTLE_S, make: bool = False) -> list[Outcome]:
    """One pass over every site's folder: each waiting file attached or failed, in order; a
    folder that names no site is one outcome of its own (its files stay)."""
    now = time.time()
    stamp = datetime.fromtimestamp(now, UTC).strftime("%Y%m%dT%H%M%SZ")
    found, strangers = site_folders(Path(root), make=make)
    out = [
        Outcome(name, "", error=f"no site named '{name}' (folders are named as the sites)")
        for name in strangers
    ]
    for site, folder in found:
        waiting = _waiting(folder, settle, now)
        if waiting:
            loops = list(Loop.objects.filter(site=site))
            out += [take(site, loops, path, stamp) for path in waiting]
    return out
