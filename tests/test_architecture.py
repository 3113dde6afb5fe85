"""The package's layering (docs/architecture.md), read from the source with ``ast``:
no import cycle anywhere in ``mmctl`` (function-level imports included), and no module
imports a higher layer."""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "mmctl"

#: top-level subpackage / module -> layer (a lower layer never imports a higher one)
LAYERS = {"errors": 0, "_checks": 0, "_io": 0, "_jit": 0, "_kdata": 0, "_params": 0,
          "models": 1, "multiagent": 2, "control": 3, "plants": 3.5, "sim": 4, "analysis": 5,
          "viz": 5, "campaign": 6, "study": 7, "cli": 8, "__main__": 9}


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    """mmctl modules imported anywhere in the file (absolute names)."""
    mod = _module_name(path)
    pkg = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
    out = set()
    tree = ast.parse(path.read_text(encoding="utf-8"))
    typing_only = set()                 # imports under `if TYPE_CHECKING:` (no runtime edge)
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            typing_only |= {id(n) for b in node.body for n in ast.walk(b)}
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("mmctl")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[:len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not target.startswith("mmctl"):
                continue
            out.add(target)
            for a in node.names:                         # "from . import kernels"
                cand = f"{target}.{a.name}"
                if (ROOT.parent / Path(*cand.split("."))).with_suffix(".py").exists() or \
                        (ROOT.parent / Path(*cand.split("."))).is_dir():
                    out.add(cand)
    out.discard(mod)
    return out


def _graph() -> dict[str, set[str]]:
    files = [p for p in ROOT.rglob("*.py") if "__pycache__" not in p.parts]
    mods = {_module_name(p): p for p in files}
    return {m: {i for i in _imports(p) if i in mods} for m, p in mods.items()}


def _layer(mod: str) -> int | None:
    parts = mod.split(".")
    return LAYERS.get(parts[1]) if len(parts) > 1 else None


def test_no_import_cycle():
    g = _graph()
    # a package's __init__ re-exporting its own modules is not a cycle of the design:
    # drop edges from a module to its ancestors' __init__ files
    for m in g:
        g[m] = {i for i in g[m] if not m.startswith(i + ".")}
    color, stack, cycles = {}, [], []

    def visit(u):
        color[u] = 1
        stack.append(u)
        for v in sorted(g[u]):
            if color.get(v) == 1:
                cycles.append(stack[stack.index(v):] + [v])
            elif v not in color:
                visit(v)
        stack.pop()
        color[u] = 2
    for u in sorted(g):
        if u not in color:
            visit(u)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles[:10])


def test_no_module_imports_a_higher_layer():
    bad = []
    for m, deps in _graph().items():
        lm = _layer(m)
        if lm is None:
            continue
        for d in deps:
            ld = _layer(d)
            if ld is not None and ld > lm:
                bad.append(f"{m} (layer {lm}) imports {d} (layer {ld})")
    assert not bad, "\n".join(sorted(bad))


#: packages that hold data only (scenario files, URDFs)
DATA_PACKAGES = {"scenarios", "urdf"}


def test_every_subpackage_has_a_layer():
    # a new subpackage must be placed in LAYERS (and in docs/architecture.md)
    for p in ROOT.iterdir():
        if p.is_dir() and (p / "__init__.py").exists() and p.name not in DATA_PACKAGES:
            assert p.name in LAYERS, f"mmctl/{p.name} has no layer"


#: what ``mmctl --help`` must not load: seconds of imports a user waits for before
#: reading a help text (the commands import them when they run)
HEAVY = ("numba", "pinocchio", "yourdfpy", "trimesh", "distributed", "dask", "pandas",
         "pyarrow", "matplotlib", "meshcat", "scipy")


def test_the_help_texts_load_no_heavy_library():
    import json
    import subprocess
    import sys
    code = ("import json, sys\n"
            "from mmctl.cli import COMMANDS, build_parser\n"
            "p = build_parser()\n"
            "for c in COMMANDS:\n"
            "    try:\n"
            "        p.parse_args([c, '--help'])\n"
            "    except SystemExit:\n"
            "        pass\n"
            f"print(json.dumps(sorted(m for m in {HEAVY!r} if m in sys.modules)))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=Path(__file__).parent)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


def test_lazy_packages_export_their_submodules_objects():
    import importlib
    for pkg in ("mmctl.models", "mmctl.multiagent", "mmctl.campaign"):
        mod = importlib.import_module(pkg)
        assert sorted(mod._WHERE) == sorted(mod.__all__), pkg
        for name, sub in mod._WHERE.items():
            assert getattr(mod, name) is getattr(importlib.import_module(f"{pkg}.{sub}"), name)
        assert set(mod.__all__) <= set(dir(mod))
