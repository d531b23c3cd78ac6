"""The REST API (FastAPI). Build the app with `services.api.app.create_app()`; every route
lives under `/api/v1`, one router per resource in `routes/`."""
