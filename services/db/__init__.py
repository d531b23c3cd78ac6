"""The service data layer: models (models.py), engines and sessions (session.py),
migrations (migrate.py) and one CRUD module per resource (accounts, subjects, capture,
runs, artifacts, batches). CRUD functions flush; the caller commits."""
