"""The result backend of processes that only send tasks (the API's dispatcher).

Celery's Redis backend subscribes, over pub/sub, to the result of every task it sends, so that
`AsyncResult.get()` returns fast, and unsubscribes when the AsyncResult is garbage collected.
A sender that never waits gains nothing from that, and once Redis restarts the subscriber gives
up for good ("The Celery application must be restarted"), raising from every later
unsubscribe. This backend neither subscribes nor unsubscribes; storing and reading results
(chords, `AsyncResult.state`) works as before. Do not `.get()` results through it.
"""

from __future__ import annotations

from typing import Any

from celery.backends.redis import RedisBackend


class SendOnlyRedisBackend(RedisBackend):
    def on_task_call(self, producer: Any, task_id: str) -> dict[str, Any]:
        return {}

    # A chord's GroupResult registers its members as pending, which subscribes too.
    def add_pending_result(
        self, result: Any, weak: bool = False, start_drainer: bool = True
    ) -> Any:
        return result

    def add_pending_results(self, results: Any, weak: bool = False) -> list[Any]:
        return list(results)

    def on_result_fulfilled(self, result: Any) -> None:
        return None
