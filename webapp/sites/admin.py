"""The Django admin of sites and memberships, for staff."""

from django.contrib import admin
from django.contrib.auth import get_user_model
from django.contrib.auth.admin import UserAdmin

from webapp.sites.models import FirstPassword, Membership, Site


class MembershipInline(admin.TabularInline):
    model = Membership
    extra = 1
    autocomplete_fields = ["user"]


@admin.register(Site)
class SiteAdmin(admin.ModelAdmin):
    list_display = ["name", "timezone", "temperature_unit", "created_at"]
    search_fields = ["name"]
    inlines = [MembershipInline]


@admin.register(Membership)
class MembershipAdmin(admin.ModelAdmin):
    list_display = ["user", "site", "role"]
    list_filter = ["role", "site"]
    search_fields = ["user__username", "site__name"]


User = get_user_model()
admin.site.unregister(User)


@admin.register(User)
class UserAdminWithFirstPassword(UserAdmin):
    """Django's user admin; a user that staff add here changes the password staff gave at the
    first login (``webapp.sites.passwords``)."""

    def save_model(self, request, obj, form, change):
        super().save_model(request, obj, form, change)
        if not change:
            FirstPassword.objects.get_or_create(user=obj)
