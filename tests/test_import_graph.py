"""The import graph between the project's packages has no cycles, and pipeline/ stays pure.

Every absolute import counts, function-level ones included: a cycle hidden in a function still
ties two packages together. Top-level modules of ``services`` (settings, storage, ...) are
nodes of their own, so ``services.db -> services.settings`` is not a cycle with
``services.storage -> services.db``.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = (
    "pipeline",
    "models",
    "training",
    "benchmarks",
    "services/api",
    "services/worker",
    "services/db",
    "services/cli",
)
SERVICES_SUBPACKAGES = {"api", "worker", "db", "cli", "dashboard"}
PIPELINE_FORBIDDEN = ("fastapi", "starlette", "celery", "kombu", "redis", "sqlalchemy", "services")

Edge = tuple[str, str]
Where = list[str]


def node_of(module: str) -> str | None:
    """The graph node a dotted module name belongs to (None: outside the project)."""
    parts = module.split(".")
    if parts[0] == "services":
        if len(parts) == 1:
            return "services"
        if parts[1] in SERVICES_SUBPACKAGES:
            return f"services/{parts[1]}"
        return f"services.{parts[1]}"
    if parts[0] in ("pipeline", "models", "training", "benchmarks"):
        return parts[0]
    return None


def imports_of(path: Path) -> list[tuple[str, int]]:
    """Absolute imports in ``path``: (module, line)."""
    out: list[tuple[str, int]] = []
    for n in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(n, ast.ImportFrom) and n.module and n.level == 0:
            out.append((n.module, n.lineno))
            # `from services import client` names a module, not an attribute
            out.extend((f"{n.module}.{a.name}", n.lineno) for a in n.names)
        elif isinstance(n, ast.Import):
            out.extend((a.name, n.lineno) for a in n.names)
    return out


def source_files() -> list[Path]:
    files = [p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")]
    files += [p for p in (ROOT / "services").glob("*.py") if p.name != "__init__.py"]
    return sorted(files)


def import_edges() -> dict[Edge, Where]:
    edges: dict[Edge, Where] = defaultdict(list)
    for path in source_files():
        rel = path.relative_to(ROOT)
        src = node_of(".".join(rel.with_suffix("").parts))
        for module, line in imports_of(path):
            dst = node_of(module)
            if src and dst and dst != src and dst != "services":
                where = f"{rel}:{line}"
                if where not in edges[(src, dst)]:
                    edges[(src, dst)].append(where)
    return edges


def cycles(edges: dict[Edge, Where]) -> list[list[str]]:
    """Strongly connected components with more than one node (Tarjan)."""
    graph: dict[str, set[str]] = defaultdict(set)
    for a, b in edges:
        graph[a].add(b)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def cycle_report(edges: dict[Edge, Where]) -> list[str]:
    """Each cycle, and the imports that make it."""
    report = []
    for comp in cycles(edges):
        report.append(" <-> ".join(comp))
        for (a, b), where in sorted(edges.items()):
            if a in comp and b in comp:
                report.append(f"  {a} -> {b}: {', '.join(where)}")
    return report


def test_no_cycles_between_packages() -> None:
    report = cycle_report(import_edges())
    assert not report, "import cycles between packages:\n" + "\n".join(report)


#: The chain's stages, each a folder of pipeline/ (and the engine that runs them, `run`).
STAGES = ("pose", "sync", "triangulation", "filtering", "enhancement", "opensim", "run")


def stage_of(module: str) -> str | None:
    """Inside pipeline/: a folder is one node (a stage), a root module is its own (the shared
    types); None outside pipeline/."""
    parts = module.split(".")
    if parts[0] != "pipeline" or len(parts) == 1:
        return None
    if (ROOT / "pipeline" / parts[1]).is_dir():
        return f"pipeline/{parts[1]}"
    return f"pipeline.{parts[1]}"


def stage_edges() -> dict[Edge, Where]:
    edges: dict[Edge, Where] = defaultdict(list)
    for path in sorted((ROOT / "pipeline").rglob("*.py")):
        rel = path.relative_to(ROOT)
        src = stage_of(".".join(rel.with_suffix("").parts))
        for module, line in imports_of(path):
            dst = stage_of(module)
            if src and dst and dst != src and f"{rel}:{line}" not in edges[(src, dst)]:
                edges[(src, dst)].append(f"{rel}:{line}")
    return edges


def test_the_stages_are_folders_with_no_cycle_between_them() -> None:
    assert all((ROOT / "pipeline" / s / "__init__.py").is_file() for s in STAGES)
    edges = stage_edges()
    report = cycle_report(edges)
    assert not report, "import cycles between pipeline stages:\n" + "\n".join(report)
    # the stages never reach into the engine that runs them
    into_run = [w for (a, b), w in edges.items() if b == "pipeline/run" and a != "pipeline/run"]
    assert not into_run, into_run


def test_pipeline_imports_no_web_queue_or_db_code() -> None:
    bad = []
    for path in sorted((ROOT / "pipeline").rglob("*.py")):
        for module, line in imports_of(path):
            if module.split(".")[0] in PIPELINE_FORBIDDEN:
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {module}")
    assert not bad, "pipeline/ must not import web, queue or DB code:\n" + "\n".join(bad)


def test_the_check_sees_a_cycle() -> None:
    edges = {("a", "b"): ["x.py:1"], ("b", "c"): ["y.py:2"], ("c", "a"): ["z.py:3"]}
    assert cycles(edges) == [["a", "b", "c"]]
    assert cycles({("a", "b"): ["x.py:1"]}) == []
