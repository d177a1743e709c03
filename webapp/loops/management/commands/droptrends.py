"""``python manage.py droptrends ROOT``: watch the drop folder of every site under ROOT.

A trend CSV dropped into ``ROOT/<site name>/`` is attached to the loop its file name starts
with and gets its health figures (``webapp.loops.dropfolder``); one line a file says what
became of it. ``--once`` scans once and ends (e.g. from cron); otherwise it scans every
``--interval`` seconds until stopped.
"""

from __future__ import annotations

import time
from pathlib import Path

from django.core.management.base import BaseCommand

from webapp.loops import dropfolder


class Command(BaseCommand):
    help = "Attach the trend CSVs dropped into ROOT/<site name>/ to their loops, by file name."

    def add_arguments(self, parser):
        parser.add_argument("root", type=Path, help="the folder that holds a folder per site")
        parser.add_argument("--once", action="store_true", help="scan once, then end")
        parser.add_argument("--interval", type=float, default=10.0, help="s between scans")
        parser.add_argument(
            "--settle",
            type=float,
            default=dropfolder.SETTLE_S,
            help="s a file must stand unchanged before it is taken (it may be being written)",
        )

    def handle(self, *args, root: Path, once: bool, interval: float, settle: float, **options):
        dropfolder.site_folders(root, make=True)
        self.stdout.write(f"droptrends: watching {root.resolve()} (a folder per site)")
        said = set()  # a folder that names no site is said once, not at every scan
        while True:
            for outcome in dropfolder.scan(root, settle=settle):
                if not outcome.file:
                    if outcome.site in said:
                        continue
                    said.add(outcome.site)
                write = self.stderr.write if outcome.error else self.stdout.write
                write(outcome.line())
            if once:
                return
            time.sleep(interval)
