"""The loops' API routes (/api/v1/loops/...), included by the API's URL map (``api/urls.py``)."""

from rest_framework.routers import SimpleRouter

from webapp.loops import api

router = SimpleRouter()
router.register("loops", api.LoopViewSet, basename="api-loop")

urlpatterns = router.urls
