from django.urls import path

from webapp.protocols import views

urlpatterns = [
    path("protocols/criteria/<str:kind>/<int:pk>/", views.criteria_edit, name="protocol-criteria"),
    path("protocols/new/", views.protocol_new, name="protocol-new"),
    path("protocols/<int:pk>/", views.protocol_detail, name="protocol"),
    path("protocols/<int:pk>/document/", views.protocol_document, name="protocol-document"),
    path("protocols/<int:pk>/pdf/", views.protocol_pdf, name="protocol-pdf"),
    path("protocols/<int:pk>/edit/", views.protocol_edit, name="protocol-edit"),
    path("protocols/<int:pk>/accept/", views.protocol_accept, name="protocol-accept"),
    path("protocols/<int:pk>/amend/", views.protocol_amend, name="protocol-amend"),
    path("protocols/<int:pk>/verify/", views.protocol_verify, name="protocol-verify"),
]
