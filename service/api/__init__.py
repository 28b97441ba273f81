"""The REST campaign service: FastAPI app (``app.create_app``), settings, auth and routes."""
