# Production: API, pose workers (GPU-able) and CPU workers on Redis + PostgreSQL, sharing an
# artifacts volume. `docker compose up --scale worker-cpu=4` adds CPU workers. The commands
# and MARKERFLOW_* variables are the ones the test suite runs (tests/test_compose.py checks).
x-markerflow: &markerflow
  build: .
  image: markerflow:latest
  environment: &env
    MARKERFLOW_ENVIRONMENT: production
    MARKERFLOW_DATABASE_URL: postgresql+psycopg://markerflow:markerflow@postgres:5432/markerflow
    MARKERFLOW_REDIS_URL: redis://redis:6379/0
    MARKERFLOW_DATA_DIR: /data
    MARKERFLOW_ARTIFACTS_DIR: /data/artifacts
    MARKERFLOW_SECRET_KEY: ${MARKERFLOW_SECRET_KEY:?set MARKERFLOW_SECRET_KEY to a long random value}
  volumes:
    - artifacts:/data
  depends_on:
    postgres:
      condition: service_healthy
    redis:
      condition: service_healthy

services:
  postgres:
    image: postgres:16
    # An API process may hold 40 connections (a pool of 32 + 8), each worker process a few:
    # the default of 100 would be tight with 2 API processes and scaled workers.
    command: ["postgres", "-c", "max_connections=200"]
    environment:
      POSTGRES_USER: markerflow
      POSTGRES_PASSWORD: markerflow
      POSTGRES_DB: markerflow
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "markerflow"]
      interval: 5s
      retries: 20

  redis:
    image: redis:7
    # Queued tasks survive a Redis restart.
    command: ["redis-server", "--appendonly", "yes"]
    volumes:
      - redisdata:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      retries: 20

  migrate:
    <<: *markerflow
    command: ["alembic", "upgrade", "head"]
    restart: "no"

  api:
    <<: *markerflow
    # Two processes: one is bound to a core by the GIL (see docs/service.md, Concurrency).
    # No proxy is trusted for X-Forwarded-For (uvicorn trusts 127.0.0.1 by default): behind
    # one, name its address here so the rate limit counts each client's own address.
    command: ["uvicorn", "--factory", "services.composition:create_production_app",
              "--host", "0.0.0.0", "--port", "8000", "--workers", "2",
              "--no-proxy-headers"]
    ports:
      - "8000:8000"
    depends_on:
      migrate:
        condition: service_completed_successfully

  worker-pose:
    <<: *markerflow
    command: ["celery", "-A", "services.worker.app", "worker", "-Q", "pose",
              "--concurrency", "1", "--hostname", "pose@%h"]
    depends_on:
      migrate:
        condition: service_completed_successfully
    # On a GPU host, uncomment to give pose workers the GPU (onnxruntime-gpu in the image).
    # deploy:
    #   resources:
    #     reservations:
    #       devices: [{driver: nvidia, count: 1, capabilities: [gpu]}]

  worker-cpu:
    <<: *markerflow
    command: ["celery", "-A", "services.worker.app", "worker", "-Q", "cpu",
              "--concurrency", "1", "--hostname", "cpu@%h"]
    deploy:
      replicas: 2
    depends_on:
      migrate:
        condition: service_completed_successfully

volumes:
  artifacts:
  pgdata:
  redisdata:
