"""API permissions: members read, engineers write; querysets already hide other sites."""

from rest_framework.permissions import SAFE_METHODS, BasePermission

from webapp.sites import access


class SiteRole(BasePermission):
    message = "viewers can read but not change anything"

    def has_permission(self, request, view) -> bool:
        return bool(request.user and request.user.is_authenticated)

    def has_object_permission(self, request, view, obj) -> bool:
        site_id = obj.site_id
        if (
            request.method in SAFE_METHODS
            and getattr(view, "action", None) not in view.write_actions
        ):
            return access.role_at(request.user, site_id) is not None
        return access.can_edit(request.user, site_id)
