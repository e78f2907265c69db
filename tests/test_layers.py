"""The layers of cosim/: every import runs from a higher layer to a lower one (or stays in its
own room), and the engine imports nothing of the paper, of crane/ or of an FMU package.

A small AST walk over the sources, the lazy imports inside functions included."""
import ast
from pathlib import Path

COSIM = Path(__file__).resolve().parent.parent / "cosim"
#: the rooms of cosim/, lowest first; a room imports from rooms of lower layers and from itself
LAYERS = (("cosim.text",), ("cosim.system",), ("cosim.limits",), ("cosim.scenario",), ("cosim.engine",), ("cosim.ssp", "cosim.swap"), ("cosim.paper",),
          ("cosim.studies", "cosim.view", "cosim.export"), ("cosim.report",), ("cosim.commands",),
          ("cosim.cli",), ("cosim",))
#: what the engine must not import: the paper's layer and the project's model and FMU packages
NOT_FOR_THE_ENGINE = ("cosim.paper", "crane", "fmu_framework", "fmu_plant", "fmu_controller", "fmu_testbed",
                      "fmu_blocks", "testbed", "build_fmus", "pythonfmu", "pythonfmu3")


def room(module):
    """(layer, room) of a module name such as cosim.engine.master."""
    for layer, rooms in enumerate(LAYERS):
        for name in sorted(rooms, key=len, reverse=True):
            if module == name or (name != "cosim" and module.startswith(name + ".")):
                return layer, name
    return len(LAYERS) - 1, "cosim"


def imported(path, module, tree):
    """The absolute names ``tree`` (the source of ``module``, at ``path``) imports, with lines."""
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from ((alias.name, node.lineno) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = ".".join(package[:len(package) - node.level + 1] + ([node.module] if node.module else [])) \
                if node.level else node.module
            if node.module is None:  # from . import a, b: the modules a and b
                yield from ((f"{base}.{alias.name}", node.lineno) for alias in node.names)
            else:
                yield base, node.lineno


def violations(sources):
    """["file:line: a imports b (why)"] for {path: (module, source text)}."""
    found = []
    for path, (module, text) in sources.items():
        layer, own = room(module)
        for name, line in imported(path, module, ast.parse(text)):
            if own == "cosim.engine" and any(name == bad or name.startswith(bad + ".") for bad in NOT_FOR_THE_ENGINE):
                found.append(f"{path}:{line}: the engine imports {name}")
            if not name.startswith("cosim"):
                continue
            their_layer, theirs = room(name)
            if their_layer > layer or (their_layer == layer and theirs != own):
                found.append(f"{path}:{line}: {module} ({own}) imports {name} ({theirs}), which is not below it")
    return found


def _sources():
    sources = {}
    for path in sorted(COSIM.rglob("*.py")):
        parts = path.relative_to(COSIM.parent).with_suffix("").parts
        module = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        sources[path.relative_to(COSIM.parent)] = (module, path.read_text(encoding="utf-8"))
    return sources


def test_every_import_of_cosim_runs_down_the_layers():
    sources = _sources()
    assert len(sources) >= 30
    assert violations(sources) == []


def test_the_check_finds_an_import_that_runs_up():
    """A module of the engine that reached for the paper's metrics, and one for crane/, lazily."""
    bad = {Path("cosim/engine/probe.py"): ("cosim.engine.probe", "from ..paper import metrics\n"
                                                                 "def f():\n    from crane import laws\n"),
           Path("cosim/ssp/probe.py"): ("cosim.ssp.probe", "from ..swap import load\n"),
           Path("cosim/paper/probe.py"): ("cosim.paper.probe", "from cosim.studies.study import Study\n")}
    found = violations(bad)
    assert len(found) == 5, found
    assert any("the engine imports crane" in line for line in found)
    assert any("cosim.ssp.probe (cosim.ssp) imports cosim.swap (cosim.swap)" in line for line in found)
    assert any("cosim.paper.probe (cosim.paper) imports cosim.studies.study" in line for line in found)
