"""The measured data's API routes (trends, calibrations, model versions), included by the API's
URL map (``api/urls.py``)."""

from rest_framework.routers import SimpleRouter

from webapp.measured import api

router = SimpleRouter()
router.register("trends", api.TrendViewSet, basename="trend")
router.register("calibrations", api.CalibrationViewSet, basename="calibration")
router.register("model-versions", api.ModelVersionViewSet, basename="model-version")

urlpatterns = router.urls
