"""``python manage.py bootstrap``: database tables, a first user and site, the bundled examples.

Safe to run again: it creates only what is missing and prints how to log in each time. The
first password comes from LOOPCHECK_ADMIN_PASSWORD or is generated and kept in
var/first-login.txt (readable by the owner only).
"""

from __future__ import annotations

import json
import secrets
from pathlib import Path

from django.conf import settings
from django.contrib.auth import get_user_model
from django.core.management import call_command
from django.core.management.base import BaseCommand
from rest_framework.authtoken.models import Token

from webapp.assessments import configform, systems
from webapp.assessments.models import Assessment
from webapp.sites.models import FirstPassword, Membership, Role, Site


class Command(BaseCommand):
    help = "Create the tables, a first engineer and site, and draft assessments of the bundled examples."

    def add_arguments(self, parser):
        parser.add_argument("--username", default=settings.ADMIN_USER)
        parser.add_argument("--site", default=settings.BOOTSTRAP_SITE)
        parser.add_argument("--url", default=settings.SITE_URL)
        parser.add_argument(
            "--no-examples", action="store_true", help="do not add the example drafts"
        )

    def handle(self, *args, username, site, url, no_examples, **options):
        call_command("migrate", interactive=False, verbosity=0)
        User = get_user_model()
        login_file = Path(settings.VAR_DIR) / "first-login.txt"
        user = User.objects.filter(username=username).first()
        if user is None:
            password = settings.ADMIN_PASSWORD or secrets.token_urlsafe(9)
            # The first user administers the installation (/admin/: users, sites, members).
            user = User.objects.create_superuser(username=username, password=password)
            if not settings.ADMIN_PASSWORD:  # generated and shown: changed at the first login
                FirstPassword.objects.get_or_create(user=user)
            login_file.write_text(f"{username}\n{password}\n")
            login_file.chmod(0o600)
        elif login_file.is_file() and login_file.read_text().split("\n")[0] == username:
            password = login_file.read_text().split("\n")[1]
        else:
            password = "(unchanged; set it with: python manage.py changepassword " + username + ")"
        the_site, _ = Site.objects.get_or_create(name=site)
        Membership.objects.get_or_create(user=user, site=the_site, defaults={"role": Role.ENGINEER})
        token, _ = Token.objects.get_or_create(user=user)
        added = [] if no_examples else self._examples(the_site, user)

        out = self.stdout.write
        out("")
        out(self.style.SUCCESS("Loopcheck is ready."))
        out(f"  Open      {url}")
        out(f"  Log in as {username} / {password}")
        out(
            f"  API token {token.key}  (header 'Authorization: Token {token.key}'; docs at {url}api/v1/docs/)"
        )
        types = [t["name"] for t in systems.system_types()]
        if types:
            out("  Bundled system types (New assessment -> System): " + ", ".join(types))
        if added:
            out(
                "  Example assessments added as drafts (open one and press Start): "
                + ", ".join(added)
            )
        out("")

    def _examples(self, site: Site, user) -> list[str]:
        """Draft assessments from examples/*.json that validate and are not there yet."""
        folder = Path(settings.BASE_DIR) / "examples"
        added = []
        for path in sorted(folder.glob("*.json")):
            try:
                config = json.loads(path.read_text())
            except (OSError, json.JSONDecodeError):
                continue
            if (
                not isinstance(config, dict)
                or isinstance(config.get("system"), dict)
                and "fmu" in config["system"]
            ):
                continue
            name = str(config.get("name") or path.stem)[:200]
            if Assessment.objects.filter(site=site, name=name).exists():
                continue
            if configform.validate(config):
                self.stderr.write(f"  (skipped example {path.name}: it does not validate)")
                continue
            Assessment.objects.create(site=site, name=name, config=config, created_by=user)
            added.append(name)
        return added
