"""`GET /health`: the API, and, where a probe is plugged in, the worker, the broker and the
age of the oldest task waiting in the queue.

The probe (services.queue_contract.HealthProbe) comes from the worker package
(services.worker.health), as the dispatcher does, so the API imports no Celery. `status` is
"ok" when nothing watched is down, else "degraded"; the answer is 200 either way (the API
itself is up), so read `status`, not the code.
"""

from __future__ import annotations

from typing import Literal

from fastapi import Request
from pydantic import BaseModel

from services.queue_contract import ComponentHealth, HealthProbe, QueueHealth


class Health(BaseModel):
    status: Literal["ok", "degraded"]
    version: str
    worker: ComponentHealth
    broker: ComponentHealth
    queue: QueueHealth


def health_report(request: Request, version: str) -> Health:
    probe: HealthProbe = request.app.state.health_probe
    worker, broker, queue = probe.worker(), probe.broker(), probe.queue()
    down = worker.alive is False or broker.alive is False
    return Health(
        status="degraded" if down else "ok",
        version=version,
        worker=worker,
        broker=broker,
        queue=queue,
    )
