"""The long black-box schemathesis run (issue 27: every check, at least 20,000 cases) against
a real `markerflow serve` on 127.0.0.1, in a scratch data folder with its own key:

    .venv/bin/python -m benchmarks.schemathesis_run --max-examples 700 --seed 27

Extra arguments go to `st run`; its summary (cases, failures) is the result. The config is
benchmarks/schemathesis.toml, the same as the in-suite test's (tests/services/api/
test_schemathesis.py, a short run for CI). The fuzzing admin's token is made after
`DECOY_TOKENS` others, so that `DELETE /auth/tokens/{id}` with a small generated id revokes a
decoy and not the token the run depends on.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks.fault_stack import ServeStack
from services.db import accounts
from services.db.engine import session_scope

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "benchmarks" / "schemathesis.toml"
DECOY_TOKENS = 1000


def fuzz_token(stack: ServeStack) -> str:
    """An admin's token, made after DECOY_TOKENS tokens of another user."""
    with session_scope(stack.settings.database_url) as db:
        decoy, _ = accounts.create_user_with_token(db, email="decoy@example.org")
        for i in range(DECOY_TOKENS - 1):
            accounts.create_token(db, decoy, name=f"decoy{i}")
        _, issued = accounts.create_user_with_token(db, email="fuzz@example.org", is_admin=True)
        return issued.plaintext


def run(st_args: list[str]) -> int:
    """`st run` with every check against a fresh serve; its exit status."""
    st = Path(sys.executable).with_name("st")
    # schemathesis sends wrong tokens on purpose (ignored_auth): do not lock it out.
    os.environ.setdefault("MARKERFLOW_AUTH_FAILURES_PER_MINUTE", "1000000")
    with tempfile.TemporaryDirectory(prefix="schemathesis-") as tmp:
        stack = ServeStack(Path(tmp))
        stack.start()
        try:
            token = fuzz_token(stack)
            cmd = [str(st), "--config-file", str(CONFIG), "run"]
            cmd += [f"{stack.base_url}/api/v1/openapi.json", "--checks", "all"]
            cmd += ["--workers", "1", "--suppress-health-check", "all"]
            cmd += ["-H", f"Authorization: Bearer {token}", *st_args]
            code = subprocess.run(cmd, check=False).returncode
        finally:
            stack.stop()
        print(f"serve answered {server_errors(stack.tmp / 'serve.log')} requests with a 5xx")
        return code


def server_errors(log: Path) -> int:
    """Responses with a 5xx status in serve's access log, counted apart from schemathesis."""
    return len(re.findall(r'HTTP/[0-9.]+" 5[0-9][0-9] ', log.read_text(errors="replace")))


if __name__ == "__main__":
    sys.exit(run(sys.argv[1:]))
