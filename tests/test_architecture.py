"""The floor rule: ``pa10_gym`` <- ``baselines`` <- ``agents``, never importing upward, and no import cycles.

Every module of the three packages is parsed with :mod:`ast`; every ``import`` statement counts,
at module level or inside a function, a class or an ``if TYPE_CHECKING`` block. The module list
of ``docs/architecture.md`` and the table of the README's architecture section are checked
against the modules on disk, so that both stay true.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: Package -> floor; a module may import its own floor and the floors below.
FLOORS: dict[str, int] = {"pa10_gym": 0, "baselines": 1, "agents": 2}


def module_files(root: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every module of the floor packages under ``root``."""
    modules = {}
    for package in FLOORS:
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules[".".join(parts)] = path
    return modules


def imports_of(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The project modules that module ``name`` (at ``path``) imports, anywhere in its body.

    ``from package import name`` counts as importing the submodule ``package.name`` where one
    exists, otherwise the package itself; relative imports are resolved against ``name``.
    """
    tree = ast.parse(path.read_text(), filename=str(path))
    is_package = path.name == "__init__.py"
    found: set[str] = set()

    def add(dotted: str) -> None:
        while dotted and dotted not in modules:  # `import a.b.c` where c is an attribute
            dotted = dotted.rpartition(".")[0]
        if dotted:
            found.add(dotted)

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(alias.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_package else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            for alias in node.names:
                submodule = f"{source}.{alias.name}"
                add(submodule if submodule in modules else source)
    found.discard(name)
    return found


def import_graph(root: Path) -> dict[str, set[str]]:
    """Module -> the project modules it imports."""
    modules = module_files(root)
    return {name: imports_of(name, path, modules) for name, path in modules.items()}


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    """``importer -> imported`` for every import of a higher floor."""
    floor = {name: FLOORS[name.split(".")[0]] for name in graph}
    return sorted(f"{a} -> {b}" for a, targets in graph.items() for b in targets if floor[b] > floor[a])


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import cycles: each strongly connected component of more than one module (Tarjan), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in sorted(graph[node]):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return sorted(components)


def test_no_module_imports_a_higher_floor():
    assert upward_imports(import_graph(ROOT)) == []


def test_no_import_cycles_between_modules():
    assert cycles(import_graph(ROOT)) == []


def test_no_library_module_exits_the_process():
    """Only the command line ends the process; library functions raise the project's errors."""
    exits = []
    for name, path in module_files(ROOT).items():
        if name == "agents.cli":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Name) and node.id == "SystemExit":
                exits.append(f"{name}:{node.lineno} SystemExit")
            elif isinstance(node, ast.Attribute) and node.attr == "exit" and getattr(node.value, "id", "") == "sys":
                exits.append(f"{name}:{node.lineno} sys.exit")
    assert exits == []


def test_the_graph_sees_every_module_and_function_level_imports():
    graph = import_graph(ROOT)
    assert {"pa10_gym.env", "baselines.policy", "agents.cli", "agents.registry"} <= set(graph)
    assert "agents.models.policy" in graph["agents.registry"]  # imported inside make_named_policy
    assert "baselines.policy" in graph["agents.registry"]


def _write(root: Path, files: dict[str, str]) -> None:
    for package in FLOORS:
        (root / package).mkdir(exist_ok=True)
        (root / package / "__init__.py").touch()
    for relative, text in files.items():
        (root / relative).write_text(text)


def test_the_checks_catch_an_upward_import_and_a_cycle_in_a_function(tmp_path):
    _write(
        tmp_path,
        {
            "pa10_gym/env.py": "def make():\n    from baselines.policy import make_policy\n",
            "baselines/policy.py": "import pa10_gym.env\n",
            "agents/a.py": "from agents import b\n",
            "agents/b.py": "def f():\n    from . import a\n",
        },
    )
    graph = import_graph(tmp_path)
    assert upward_imports(graph) == ["pa10_gym.env -> baselines.policy"]
    assert cycles(graph) == [["agents.a", "agents.b"], ["baselines.policy", "pa10_gym.env"]]


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("import agents.models\n", {"agents.models"}),
        ("from agents.models import load_policy\n", {"agents.models"}),
        ("from agents import models\n", {"agents.models"}),
        ("from agents import load\n", {"agents"}),
        ("from .models import load_policy\n", {"agents.models"}),
        ("import numpy\n", set()),
    ],
)
def test_import_forms_resolve_to_modules(tmp_path, text, expected):
    _write(tmp_path, {"agents/models.py": "", "agents/x.py": text})
    assert import_graph(tmp_path)["agents.x"] == expected


# ---------------------------------------------------------------------------------------------
# The architecture as documented: docs/architecture.md lists every module, the README every top-level one.
def documented_modules(text: str) -> list[str]:
    """The dotted names of the ``- `name`: ...`` lines of the ``## Modules`` section of ``text``."""
    section = text.split("\n## Modules\n", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"^- `([\w.]+)`:", section, flags=re.MULTILINE)


def readme_table(text: str) -> dict[str, tuple[int, list[str]]]:
    """Package -> (floor, the backticked names of its modules cell) of the README's architecture table.

    Parenthesised notes of a cell are left out; a subpackage is written ``name/``.
    """
    section = text.split("\n## Architecture\n", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in section.splitlines():
        match = re.fullmatch(r"\| (\d) \| `(\w+)` \| (.+) \|", line)
        if match:
            cell = re.sub(r"\([^()]*\)", "", match.group(3))
            rows[match.group(2)] = (int(match.group(1)), re.findall(r"`([\w/]+)`", cell))
    return rows


def top_level(root: Path, package: str) -> list[str]:
    """The modules (``name``) and subpackages (``name/``) directly inside ``package``."""
    folder = root / package
    modules = [p.stem for p in folder.glob("*.py") if p.name != "__init__.py"]
    packages = [f"{p.name}/" for p in folder.iterdir() if (p / "__init__.py").is_file()]
    return sorted(modules + packages)


def test_the_architecture_document_lists_every_module_once():
    documented = documented_modules((ROOT / "docs" / "architecture.md").read_text())
    assert len(documented) == len(set(documented))
    assert sorted(documented) == sorted(module_files(ROOT))


def test_the_readme_table_names_every_top_level_module_on_its_floor():
    table = readme_table((ROOT / "README.md").read_text())
    assert set(table) == set(FLOORS)
    for package, (floor, names) in table.items():
        assert floor == FLOORS[package], package
        assert len(names) == len(set(names)) and sorted(names) == top_level(ROOT, package), package


def test_the_documentation_checks_catch_a_module_missing_from_the_lists(tmp_path):
    _write(tmp_path, {"agents/kept.py": "", "agents/new.py": ""})
    (tmp_path / "agents" / "sub").mkdir()
    (tmp_path / "agents" / "sub" / "__init__.py").touch()
    doc = "# A\n\n## Modules\n\n- `pa10_gym`: x.\n- `baselines`: x.\n- `agents`: x.\n- `agents.kept`: x.\n\n## End\n"
    assert sorted(documented_modules(doc)) != sorted(module_files(tmp_path))  # agents.new and agents.sub missing
    readme = "# R\n\n## Architecture\n\n| floor | package | modules |\n"
    readme += "| 2 | `agents` | `kept` (a note with `x`), `sub/` |\n"
    assert readme_table(readme) == {"agents": (2, ["kept", "sub/"])}
    assert top_level(tmp_path, "agents") == ["kept", "new", "sub/"]
