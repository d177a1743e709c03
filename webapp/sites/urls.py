from django.urls import path

from webapp.sites import views

urlpatterns = [
    path("", views.site_list, name="sites"),
    path("<int:pk>/members/", views.site_members, name="site-members"),
    path("invitations/<str:token>/", views.invitation, name="site-invitation"),
]
