"""One router per resource, each mounted under /api/v1 by `services.api.app`."""
