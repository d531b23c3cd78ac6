"""The Celery worker: the app (`app`), queues, one task per pipeline step, the canvases that
chain them, and the dispatcher the API queues runs with. `embedded` runs it all on one machine.
"""
