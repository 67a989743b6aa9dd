"""The package layout keeps its dependency direction (docs/architecture.md, ARCHITECTURE.md).

Every ``import`` in ``mr_isolation_env``, ``baselines`` and ``agents`` — module level and
inside functions alike, ``if TYPE_CHECKING:`` blocks included — is read with :mod:`ast`,
resolved to a project module, and checked against the allowed direction between wings.
A cycle between modules (through any import) fails too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("mr_isolation_env", "baselines", "agents", "sweeps")

#: wing -> the wings it may import (besides itself)
UTIL = "util"  # top-level leaves: compiled, atomic, disk_cache, matrix_exp, policy, errors (import only each other)
#: the agents wings: the core (agents/*.py: spec, interface, history) and two subpackages
AGENTS_CORE, AGENTS_SEARCH, AGENTS_SB3 = "agents", "agents.search", "agents.sb3"
AGENTS_WINGS = (AGENTS_CORE, AGENTS_SEARCH, AGENTS_SB3)
#: what every agents wing may import of the rest of the project
BELOW_AGENTS = {"plant", "criteria", "sim", "envs", "evaluation", "ground_motions", "baselines",
                "package", UTIL}
ALLOWED: dict[str, set[str]] = {
    UTIL: set(),
    "plant": {UTIL},
    "ground_motions": {UTIL},
    "identification": {"plant", UTIL},
    "criteria": {"plant", UTIL},
    "sim": {"plant", "criteria", "ground_motions", UTIL},
    "envs": {"plant", "criteria", "sim", "ground_motions", UTIL},
    "evaluation": {"plant", "criteria", "sim", "envs", "ground_motions", UTIL},
    # criteria and sim (below envs): the compiled whole-record loops (baselines/closed_loop.py)
    "baselines": {"plant", "criteria", "sim", "envs", "package", UTIL},
    # the agents wings (agents/__init__.py): search <- core <- sb3. The search wing (the
    # structured law, CMA-ES) needs nothing of the rest; the core (spec, interface, history)
    # knows the structured law's feature names (the `modulate` action form); the SB3 wing
    # (training, vec env, privileged critic, run files, the constant grid, the front door
    # `sb3:PATH` / `agent:NAME`) builds on both
    AGENTS_SEARCH: BELOW_AGENTS,
    AGENTS_CORE: BELOW_AGENTS | {AGENTS_SEARCH},
    AGENTS_SB3: BELOW_AGENTS | {AGENTS_CORE, AGENTS_SEARCH},
    # scale-out (sweeps on Ray, RLlib): the same factories and configs as evaluation
    "sweeps": {"plant", "criteria", "sim", "envs", "evaluation", "ground_motions", "baselines",
               *AGENTS_WINGS, "package", UTIL},
    "package": {UTIL},  # mr_isolation_env/__init__.py (its public API is imported lazily)
    "cli": {"plant", "criteria", "sim", "envs", "evaluation", "ground_motions", "identification",
            "baselines", *AGENTS_WINGS, "sweeps", "package", UTIL, "cli"},
}
TOP_LEVEL = {"compiled": UTIL, "borrow": UTIL, "atomic": UTIL, "disk_cache": UTIL, "matrix_exp": UTIL, "policy": UTIL, "errors": UTIL, "cli": "cli", "cli_train": "cli",
             "policy_names": "cli"}


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            rel = path.relative_to(ROOT).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def wing(module: str) -> str:
    parts = module.split(".")
    if parts[0] == "agents":  # agents.sb3.*, agents.search.*; the core's modules and __init__
        sub = ".".join(parts[:2])
        return sub if sub in AGENTS_WINGS else AGENTS_CORE
    if parts[0] != "mr_isolation_env":
        return parts[0]
    if len(parts) == 1:
        return "package"
    if parts[1] in TOP_LEVEL:
        return TOP_LEVEL[parts[1]]
    return parts[1]


def _resolve(module: str, node: ast.ImportFrom | ast.Import) -> list[str]:
    """Project modules named by one import statement in ``module``."""
    is_pkg = MODULES[module].name == "__init__.py"
    names: list[str] = []
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    else:
        if node.level:
            base = module.split(".")
            base = base if is_pkg else base[:-1]
            base = base[: len(base) - (node.level - 1)]
            prefix = ".".join(base + ([node.module] if node.module else []))
        else:
            prefix = node.module or ""
        names = [prefix] + [f"{prefix}.{a.name}" for a in node.names]
    out = []
    for n in names:
        while n and n not in MODULES:  # `import a.b.c` and attributes resolve to the deepest module
            n = n.rpartition(".")[0]
        if n:
            out.append(n)
    return sorted(set(out))


def import_graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for mod, path in MODULES.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        deps: set[str] = set()
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                deps.update(d for d in _resolve(mod, node) if d != mod)
        # a module's package __init__ runs before it: not an edge of the module's own making
        graph[mod] = {d for d in deps if not mod.startswith(d + ".")}
    return graph


GRAPH = import_graph()


def test_the_layout_is_what_the_docs_describe():
    for w in ("plant", "sim", "criteria", "envs", "evaluation", "ground_motions", "identification"):
        init = ROOT / "mr_isolation_env" / w / "__init__.py"
        assert init.is_file(), w
        doc = ast.get_docstring(ast.parse(init.read_text()))
        assert doc and "May import" in doc, f"{w}/__init__.py says what it may import"
    assert "mr_isolation_env.envs.env" in MODULES and "mr_isolation_env.plant.damper" in MODULES


#: the modules of each agents wing (docs/architecture.md, "The agents wings")
AGENTS_LAYOUT = {
    AGENTS_CORE: ("spec", "interface", "history"),
    AGENTS_SEARCH: ("structured", "structured_lanes", "cmaes", "__main__"),
    AGENTS_SB3: ("train", "vec_env", "privileged", "predict", "zoo", "zoo_runs", "safe_files",
                 "constant", "loading", "shipping"),
}


def test_the_agents_wings_are_what_the_docs_describe():
    """Each agents wing's ``__init__`` says what it is and what it may import; its modules
    are where the docs put them, the core holds no module the docs do not name, and
    docs/architecture.md names each wing."""
    arch = (ROOT / "docs" / "architecture.md").read_text()
    for w, mods in AGENTS_LAYOUT.items():
        init = ROOT.joinpath(*w.split("."), "__init__.py")
        doc = ast.get_docstring(ast.parse(init.read_text()))
        assert doc and "May import" in doc, f"{w}/__init__.py says what it may import"
        for m in mods:
            assert f"{w}.{m}" in MODULES, f"{w}.{m}"
            assert wing(f"{w}.{m}") == w
        assert f"`{w.replace('.', '/')}/`" in arch, f"docs/architecture.md names {w}"
    # a module added at the top level of agents/ joins the core: it has to be placed on purpose
    core = [m for m in MODULES if m.split(".")[0] == "agents" and wing(m) == AGENTS_CORE]
    assert sorted(core) == sorted([AGENTS_CORE] + [f"agents.{m}" for m in AGENTS_LAYOUT[AGENTS_CORE]])
    # the wings' own direction: search imports neither the core nor sb3; the core not sb3
    assert AGENTS_SB3 not in ALLOWED[AGENTS_SEARCH] | ALLOWED[AGENTS_CORE]
    assert AGENTS_CORE not in ALLOWED[AGENTS_SEARCH]


def test_the_agents_wings_import_no_torch_at_import_time():
    """``import agents.search`` (and the core, and the SB3 wing's front door) loads no torch
    and no Stable-Baselines3: a structured agent needs neither (a fresh interpreter)."""
    import subprocess
    import sys

    code = ("import sys, agents, agents.search, agents.search.cmaes, agents.spec, agents.interface, "
            "agents.sb3, agents.sb3.loading\n"
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'stable_baselines3'}))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_follow_the_direction(module):
    src = wing(module)
    bad = [d for d in sorted(GRAPH[module]) if wing(d) != src and wing(d) not in ALLOWED[src]]
    assert not bad, f"{module} ({src}) imports against the direction: " + ", ".join(
        f"{d} ({wing(d)})" for d in bad)


def test_no_import_cycle():
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []
    counter = [0]

    def strong(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in GRAPH[v]:
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in sorted(GRAPH):
        if v not in index:
            strong(v)
    assert not cycles, f"import cycles: {cycles}"


def test_the_allowed_direction_itself_has_no_cycle():
    seen: dict[str, int] = {}

    def visit(w: str, path: tuple[str, ...]) -> None:
        assert w not in path, f"allowed-direction cycle: {path + (w,)}"
        for d in ALLOWED[w] - {w}:
            visit(d, path + (w,))

    for w in ALLOWED:
        visit(w, ())
    assert not seen


def test_the_checker_sees_a_planted_violation():
    """The walker resolves relative imports: a plant module importing envs would be caught."""
    tree = ast.parse("from ..envs.env import MRBaseIsolationEnv\n")
    deps = _resolve("mr_isolation_env.plant.damper", tree.body[0])
    assert "mr_isolation_env.envs.env" in deps
    assert "envs" not in ALLOWED[wing("mr_isolation_env.plant.damper")]


@pytest.mark.parametrize("module, source, target", [
    # a search module reaching the SB3 wing (relative, two levels up) or the core
    ("agents.search.cmaes", "from ..sb3.loading import policy_factory\n", "agents.sb3.loading"),
    ("agents.search.structured", "from agents.spec import AgentSpec\n", "agents.spec"),
    ("agents.search", "from ..sb3 import train\n", "agents.sb3.train"),
    # the core reaching the SB3 wing, inside a function as the checker reads it
    ("agents.spec", "def f():\n    from .sb3.privileged import policy_class\n", "agents.sb3.privileged"),
])
def test_the_checker_sees_a_planted_violation_between_the_agents_wings(module, source, target):
    """The agents wings are told apart (agents.sb3.*, agents.search.*, the core's modules)
    and an import against their direction is flagged, at any depth of the tree."""
    tree = ast.parse(source)
    node = next(n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom)))
    deps = _resolve(module, node)
    assert target in deps
    src, dst = wing(module), wing(target)
    assert src != dst and dst not in ALLOWED[src], (module, target)
    assert src in ALLOWED[dst]  # the other way round is the direction


def test_only_the_sweeps_wing_imports_ray():
    """Scale-out lives in one wing (ARCHITECTURE.md): no other module imports Ray, and the
    sweeps wing imports it only inside functions (``import sweeps`` works without the extra)."""
    bad, top = [], []
    for mod, path in MODULES.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level else [])
            if any(n == "ray" or n.startswith("ray.") for n in names):
                (bad if wing(mod) != "sweeps" else top if node in tree.body else []).append(mod)
    assert not bad, f"Ray imported outside sweeps/: {sorted(set(bad))}"
    assert not top, f"Ray imported at module level in: {sorted(set(top))}"
    assert "sweeps.runner" in MODULES
