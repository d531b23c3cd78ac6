# One image for every markerflow service (api, workers, migrate); docker-compose.yml picks the
# command. Built with the same `make setup` a developer runs, without the dev extras (tests,
# lint, and torch, which from PyPI would be a CUDA build of several GB).
FROM python:3.11-slim-bookworm
RUN apt-get update \
 && apt-get install -y --no-install-recommends make nodejs npm git \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY . .
RUN make setup PYTHON=python3.11 EXTRAS=
ENV PATH=/app/.venv/bin:$PATH \
    MARKERFLOW_DATA_DIR=/data \
    MARKERFLOW_ARTIFACTS_DIR=/data/artifacts
EXPOSE 8000
