"""The package's layers: which parts may import which, checked on the source (every import, also the
ones inside functions) and, for the flying agent, in a fresh interpreter.

The rules (see ``hgam_fly/__init__.py``): the companion computer's agent never imports the simulator
or the trainer; the motion models own the airframe and know nothing of the simulator; baselines are
below the policy registry and never reach the learned policies; the MAVLink side and the mission
world stand below the simulator; no two modules import each other.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import hgam_fly

PACKAGE = Path(hgam_fly.__file__).parent

# part -> the parts it must never import, at module level or inside a function
FORBIDDEN = {
    "hgam_fly.agent": ("hgam_fly.sim", "hgam_fly.learning", "hgam_fly.cli", "hgam_fly.bench"),
    "hgam_fly.dynamics": ("hgam_fly.sim", "hgam_fly.env", "hgam_fly.mission", "hgam_fly.agent", "hgam_fly.learning"),
    "hgam_fly.world": ("hgam_fly.dynamics", "hgam_fly.env", "hgam_fly.sim", "hgam_fly.mission", "hgam_fly.agent",
                       "hgam_fly.learning", "hgam_fly.baselines", "hgam_fly.runtime", "hgam_fly.registry"),
    "hgam_fly.baselines": ("hgam_fly.learning", "hgam_fly.runtime", "hgam_fly.registry", "hgam_fly.sim",
                           "hgam_fly.agent"),
    "hgam_fly.runtime": ("hgam_fly.learning", "hgam_fly.sim", "hgam_fly.agent", "hgam_fly.registry"),
    "hgam_fly.safety": ("hgam_fly.sim", "hgam_fly.agent", "hgam_fly.learning", "hgam_fly.env"),
    "hgam_fly.link": ("hgam_fly.sim", "hgam_fly.mission", "hgam_fly.agent", "hgam_fly.learning", "hgam_fly.env"),
    "hgam_fly.mission": ("hgam_fly.sim", "hgam_fly.agent", "hgam_fly.learning"),
    "hgam_fly.env": ("hgam_fly.sim", "hgam_fly.agent", "hgam_fly.learning", "hgam_fly.mission"),
}


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path) -> set[str]:
    """Every hgam_fly module ``path`` imports, wherever the import statement stands."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.startswith("hgam_fly"):
                found.add(node.module)
                found.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("hgam_fly"))
    return found


def graph() -> dict[str, set[str]]:
    modules = {module_name(p): p for p in PACKAGE.rglob("*.py") if "_shipped" not in p.parts}
    return {m: {i for i in imports_of(p) if i in modules} for m, p in modules.items()}


def inside(module: str, part: str) -> bool:
    return module == part or module.startswith(part + ".")


def test_no_part_imports_what_it_must_not():
    bad = [f"{m} imports {i}" for m, deps in graph().items() for part, banned in FORBIDDEN.items()
           if inside(m, part) for i in deps for b in banned if inside(i, b)]
    assert bad == []


def test_no_two_modules_import_each_other():
    g = graph()
    mutual = sorted({tuple(sorted((a, b))) for a, deps in g.items() for b in deps
                     if a != b and a in g.get(b, ()) and not inside(a, b) and not inside(b, a)})
    assert mutual == []


def test_the_rules_see_imports_inside_functions(tmp_path):
    sample = tmp_path / "sample.py"
    sample.write_text("def f():\n    from hgam_fly.sim.runner import Simulator\n")
    assert "hgam_fly.sim.runner" in imports_of(sample)


def test_a_flying_agent_loads_neither_the_simulator_nor_the_trainer():
    code = (
        "import sys\n"
        "import hgam_fly.agent.__main__, hgam_fly.agent.agent, hgam_fly.agent.fly, hgam_fly.agent.cli\n"
        "from hgam_fly.agent.policy import load_agent_policy\n"
        "from hgam_fly.profile import load_profile\n"
        "p = load_profile('paper-2m1c')\n"
        "for name in ('greedy', 'hgam'):\n"
        "    load_agent_policy(name, p, index=0)\n"
        "print(sorted(m for m in sys.modules if m.startswith(('hgam_fly.sim', 'hgam_fly.learning'))))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
