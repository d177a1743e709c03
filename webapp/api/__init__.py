"""The REST API for BMS vendors and scripts: token authentication, OpenAPI 3, paginated lists."""
