"""The floor plan of the package, checked on its source (AST, no imports executed).

Every ``import gesturegen...`` and ``from gesturegen... import`` counts, at module level, inside
functions and under ``TYPE_CHECKING`` alike. An *area* is the first path component under
``src/gesturegen`` (a folder, or a top-level file such as ``pipeline.py``). Each assertion prints
the offending edges as ``importer -> imported (file:line)``.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections import defaultdict, deque
from dataclasses import dataclass
from functools import cache
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "src" / "gesturegen"
ROOT = "gesturegen"


@dataclass(frozen=True)
class Edge:
    src: str  # importing module, e.g. gesturegen.training.embedder_stage
    dst: str  # imported module, e.g. gesturegen.evaluation.models
    file: str  # path of the importing file under src/gesturegen
    line: int

    def __str__(self) -> str:
        if not self.file:  # implicit: importing a module runs its package's __init__ first
            return f"{self.src} -> {self.dst} (its package)"
        return f"{self.src} -> {self.dst} ({self.file}:{self.line})"


def _module_name(path: Path) -> str:
    parts = path.relative_to(PKG).with_suffix("").parts
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join((ROOT, *parts))


def area(module: str) -> str:
    """``gesturegen.io.bvh`` -> ``io``; ``gesturegen.pipeline`` -> ``pipeline``; the package
    itself -> ``__init__``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


@cache
def modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PKG.rglob("*.py"))}


def _resolve(name: str) -> str | None:
    """The innermost known module that ``name`` (a dotted import target) lies in."""
    mods = modules()
    while name:
        if name in mods:
            return name
        name = name.rpartition(".")[0]
    return None


@cache
def edges() -> tuple[Edge, ...]:
    mods = modules()
    out: list[Edge] = []
    for mod, path in mods.items():
        is_pkg = path.name == "__init__.py"
        rel = path.relative_to(PKG).as_posix()
        for node in ast.walk(ast.parse(path.read_text("utf-8"), filename=str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:  # relative import: resolve against this module's package
                    base = mod.split(".")
                    base = base[: len(base) - node.level + (1 if is_pkg else 0)]
                    module = ".".join([*base, *([node.module] if node.module else [])])
                else:
                    module = node.module or ""
                # `from pkg import sub` names the submodule when there is one
                targets = [
                    f"{module}.{a.name}" if f"{module}.{a.name}" in mods else module
                    for a in node.names
                ]
            for t in targets:
                if t != ROOT and not t.startswith(ROOT + "."):
                    continue
                dst = _resolve(t)
                if dst is not None and dst != mod:
                    out.append(Edge(mod, dst, rel, node.lineno))
    return tuple(sorted(set(out), key=lambda e: (e.src, e.dst, e.line)))


def _graph() -> dict[str, set[str]]:
    g: dict[str, set[str]] = defaultdict(set)
    for e in edges():
        g[e.src].add(e.dst)
    return g


def _report(title: str, items) -> str:
    lines = [str(i) for i in items]
    return f"{title} ({len(lines)}):\n  " + "\n  ".join(lines)


def _reach(start: str) -> dict[str, Edge | None]:
    """Every module that importing ``start`` runs, with the edge it was first reached by
    (package ``__init__`` files included: importing ``a.b.c`` runs ``a`` and ``a.b`` first)."""
    by_src: dict[str, list[Edge]] = defaultdict(list)
    for e in edges():
        by_src[e.src].append(e)
    for m in modules():
        parent = m.rpartition(".")[0]
        if parent:
            by_src[m].append(Edge(m, parent, "", 0))
    seen: dict[str, Edge | None] = {start: None}
    todo = deque([start])
    while todo:
        m = todo.popleft()
        for e in by_src[m]:
            if e.dst not in seen:
                seen[e.dst] = e
                todo.append(e.dst)
    return seen


def _chain(seen: dict[str, Edge | None], target: str) -> str:
    chain: list[Edge] = []
    while (e := seen[target]) is not None:
        chain.append(e)
        target = e.src
    return "\n    ".join(str(e) for e in reversed(chain))


def test_the_scan_sees_the_package():
    mods = modules()
    assert {"gesturegen.pipeline", "gesturegen.cli", "gesturegen.commands.generate"} <= set(mods)
    assert len(edges()) > 100  # the scan found the imports (a broken scan would pass everything)
    assert any(e.src == "gesturegen.cli" and e.dst == "gesturegen.config" for e in edges())


def test_no_two_areas_import_each_other():
    by_pair: dict[tuple[str, str], list[Edge]] = defaultdict(list)
    for e in edges():
        a, b = area(e.src), area(e.dst)
        if a != b:
            by_pair[(a, b)].append(e)
    bad = [
        edge
        for (a, b), es in sorted(by_pair.items())
        if (b, a) in by_pair and a < b
        for edge in (*es, *by_pair[(b, a)])
    ]
    assert not bad, _report("two-way ties between top-level areas", bad)


def test_no_module_import_cycles():
    """Tarjan's strongly connected components of the module graph: every one is a single file."""
    g = _graph()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[set[str]] = []

    def visit(v: str) -> None:  # recursion depth is bounded by the ~200 modules
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in g.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(comp)

    for v in sorted(modules()):
        if v not in index:
            visit(v)
    bad = [e for comp in cycles for e in edges() if e.src in comp and e.dst in comp]
    assert not cycles, _report(
        f"import cycles among {[sorted(c) for c in cycles]}; their edges", bad
    )


def test_inference_reaches_neither_training_nor_evaluation():
    bad = []
    for start in ("gesturegen.pipeline", "gesturegen.commands.generate"):
        seen = _reach(start)
        for m in sorted(seen):
            if area(m) in ("training", "evaluation"):
                bad.append(f"{start} reaches {m}:\n    {_chain(seen, m)}")
    assert not bad, _report("inference imports training/evaluation", bad)


def test_only_corpora_experiments_and_commands_import_corpora():
    allowed = {"corpora", "experiments", "commands"}
    bad = [e for e in edges() if area(e.dst) == "corpora" and area(e.src) not in allowed]
    assert not bad, _report("imports of gesturegen.corpora from below it", bad)


def test_training_and_evaluation_are_independent():
    bad = [
        e
        for e in edges()
        if {area(e.src), area(e.dst)} == {"training", "evaluation"} and area(e.src) != area(e.dst)
    ]
    assert not bad, _report("training <-> evaluation imports", bad)


# The floors of docs/architecture.md: an area imports only areas on lower floors.
FLOORS = {
    "__init__": 0,  # the version string (the public API loads lazily, via importlib)
    "records": 0,
    "skeleton": 0,
    "config": 0,
    "errors": 0,
    "runtime": 0,
    "client": 0,  # the stream client: stdlib, numpy and websockets only (copied by integrators)
    "labels": 1,
    "modules": 1,
    "io": 2,
    "metrics": 2,
    "dims": 2,
    "data": 3,
    "render": 3,
    "checkpoint": 4,
    "corpora": 4,
    "models": 5,
    "pipeline": 6,
    "losses": 6,
    "training": 7,
    "evaluation": 7,
    "streaming": 7,  # the incremental engine (StreamSession, step_batch) on the pipeline
    "experiments": 8,
    "serving": 8,
    "study": 8,  # the human-evaluation kit: design, stimuli, rater server, simulation, analysis
    "studio": 9,  # the score editor in the browser, on the serving machinery
    "commands": 10,
    "cli": 10,
    "__main__": 11,
}


def test_every_area_has_a_floor_and_imports_only_lower_floors():
    areas = {area(m) for m in modules()}
    assert areas == set(FLOORS), f"areas without a floor: {sorted(areas - set(FLOORS))}"
    bad = [
        e
        for e in edges()
        if area(e.src) != area(e.dst) and FLOORS[area(e.src)] <= FLOORS[area(e.dst)]
    ]
    assert not bad, _report("imports of a higher or the same floor", bad)


def test_models_and_the_data_pipeline_are_independent():
    """``models/`` and ``modules/`` never import ``data/`` (nor type-only), and ``data/`` never
    imports ``models/``: networks take tensors, the data pipeline makes them."""
    bad = [
        e
        for e in edges()
        if (area(e.src) in ("models", "modules") and area(e.dst) == "data")
        or (area(e.src) == "data" and area(e.dst) == "models")
    ]
    assert not bad, _report("models <-> data imports", bad)


def test_ground_floor_imports_nothing_above_it():
    """``records``, ``skeleton``, ``config``, ``errors`` and ``runtime`` import no other area;
    ``labels`` only ``records`` and ``errors``."""
    ground = {"records", "skeleton", "config", "errors", "runtime"}
    bad = [
        e
        for e in edges()
        if area(e.src) != area(e.dst)
        and (
            (area(e.src) in ground)
            or (area(e.src) == "labels" and area(e.dst) not in ("records", "errors"))
        )
    ]
    assert not bad, _report("ground-floor imports", bad)


def test_the_cli_layer_is_called_by_nobody_and_commands_are_independent():
    """Library code never imports ``gesturegen.commands`` or ``gesturegen.cli``; no command
    imports another (each maps its arguments to a library function)."""
    cli_layer = ("commands", "cli", "__main__")
    bad = []
    for e in edges():
        if area(e.dst) in ("commands", "cli") and area(e.src) not in cli_layer:
            bad.append(e)
        elif area(e.src) == area(e.dst) == "commands" and e.dst != "gesturegen.commands":
            bad.append(e)
    assert not bad, _report("imports of the CLI layer", bad)


def test_public_api_is_importable_and_lazy():
    """``from gesturegen import ...`` works; ``import gesturegen`` and ``--version`` stay
    free of torch."""
    code = (
        "import sys, gesturegen\n"
        "assert 'torch' not in sys.modules\n"
        "from gesturegen import ExperimentConfig, load_config\n"
        "assert isinstance(load_config(), ExperimentConfig)\n"
        "assert 'torch' not in sys.modules\n"
        "from gesturegen.cli import main\n"
        "try:\n"
        "    main(['--version'])\n"
        "except SystemExit as exc:\n"
        "    assert exc.code == 0\n"
        "assert 'torch' not in sys.modules, 'gesturegen --version imported torch'\n"
        "from gesturegen import GesturePipeline, GenerationRequest\n"
        "import gesturegen.pipeline as p\n"
        "assert GesturePipeline is p.GesturePipeline and GenerationRequest is p.GenerationRequest\n"
        "assert set(gesturegen.__all__) >= {'GesturePipeline', 'GenerationRequest', "
        "'load_config', 'ExperimentConfig'}\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
