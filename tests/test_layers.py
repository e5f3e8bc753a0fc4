"""The layers of docs/plugins.md, read from the imports: a stage never imports another stage,
the library imports no stage and no toolkit module, the toolkit no stage, the core none of them.
"""
from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PLUGINS = ROOT / "plugins"
CORE = ROOT / "skelframe"
STAGE_KINDS = ("fields", "endpoints", "graph", "embedders", "templates", "exporters", "repair", "skinning", "head")


def _module_name(path: Path) -> str:
    if PLUGINS in path.parents:
        rel = path.relative_to(PLUGINS).with_suffix("")
        parts = ["skelframe_plugins", *rel.parts]
    else:
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    """Every module ``path`` imports (absolute names, relative imports resolved), at any depth."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    me = _module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names)    # "from pkg import module"
    return out


def layer(module: str) -> str | None:
    """``core``, ``tools``, ``library``, ``toolkit``, ``stage:<kind>.<module>`` or None (not ours)."""
    parts = module.split(".")
    if parts[0] == "skelframe":
        return "tools" if len(parts) > 1 and parts[1] == "tools" else "core"
    if parts[0] != "skelframe_plugins" or len(parts) < 2:
        return "plugins-package" if parts[0] == "skelframe_plugins" else None
    if parts[1] == "lib":
        return "library"
    if parts[1] == "toolkit":
        return "toolkit"
    if parts[1] in STAGE_KINDS:
        return f"stage:{'.'.join(parts[1:3])}" if len(parts) > 2 else f"kind:{parts[1]}"
    return "unknown"


def _sources():
    return sorted(p for d in (PLUGINS, CORE) for p in d.rglob("*.py"))


ALLOWED = {
    "core": {"core"},
    "tools": {"core", "tools", "library", "toolkit"},
    "library": {"core", "library"},
    "toolkit": {"core", "library", "toolkit"},
    "stage": {"core", "tools", "library", "toolkit"},
}


@pytest.mark.parametrize("path", _sources(), ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_respect_the_layers(path):
    me = layer(_module_name(path))
    if me in ("plugins-package",) or me.startswith("kind:"):
        return                                   # package docstrings only
    group = "stage" if me.startswith("stage:") else me
    if _module_name(path) == "skelframe.cli":
        group = "tools"                          # the command line dispatches to the tools too
    bad = []
    for mod in sorted(_imports(path)):
        other = layer(mod)
        if other is None or other.startswith("kind:") or other == "plugins-package":
            continue
        if other == "unknown":
            bad.append(f"{mod} (a module outside the layers)")
        elif other.startswith("stage:"):
            if other != me:
                bad.append(f"{mod} (a stage)")
        elif other not in ALLOWED[group]:
            bad.append(f"{mod} ({other})")
    assert not bad, f"{path.relative_to(ROOT)} ({me}) may not import: " + ", ".join(bad)


def test_every_plugin_module_sits_in_a_layer():
    for path in PLUGINS.rglob("*.py"):
        assert layer(_module_name(path)) != "unknown", f"{path.relative_to(ROOT)}: put it in lib/, toolkit/ or a stage kind's folder"


def test_library_and_toolkit_register_nothing():
    for sub in ("lib", "toolkit"):
        for path in (PLUGINS / sub).rglob("*.py"):
            assert "hookimpl" not in path.read_text(encoding="utf-8"), f"{path.relative_to(ROOT)} registers a stage"


def test_every_stage_module_is_an_entry_point():
    import tomllib

    eps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"]["skelframe"]
    stage_modules = {_module_name(p) for k in STAGE_KINDS for p in (PLUGINS / k).glob("*.py") if p.name != "__init__.py"}
    assert stage_modules == set(eps.values())


def test_blocking_the_harmonic_stage_removes_it():
    # with field_harmonic blocked, a run with auto endpoints (whose check solves a Laplace
    # problem) and the geodesic field never imports the harmonic stage's module
    code = (
        "import sys\n"
        "from skelframe.meshio import load_mesh\n"
        "from skelframe.pipeline import Pipeline\n"
        "from skelframe.registry import Registry\n"
        "assert 'harmonic' not in Registry().names('field')\n"
        f"mesh = load_mesh({str(ROOT / 'examples' / 'fox' / 'fox.ply')!r})\n"
        "Pipeline({'field': {'name': 'geodesic'}, 'export': {'formats': ['json']}}).run(mesh, 148)\n"
        "print(sorted(m for m in sys.modules if m.startswith('skelframe_plugins.fields')))\n"
    )
    env = {**os.environ, "SKELFRAME_BLOCK_PLUGINS": "field_harmonic"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    loaded = out.stdout.strip().splitlines()[-1]
    assert "skelframe_plugins.fields.harmonic" not in loaded and "skelframe_plugins.fields.geodesic" in loaded


def test_the_core_names_no_concrete_stage():
    # the pipeline, the CLI and the registry reach stages through their interfaces only; the
    # default config (data, in config.py) and the contract suite's example runs may name them
    from skelframe.registry import get_registry

    reg = get_registry()
    builtin = {i.name for k in reg.kinds() for i in reg.infos(k) if i.source == "built-in"}
    builtin -= {"auto", "none"}       # the config's words for "let skelframe choose" / "skip"
    allowed = {"config.py", "testing.py", "_examples.py"}
    found = []
    for path in sorted(CORE.glob("*.py")):
        if path.name in allowed:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value in builtin:
                found.append(f"{path.name}:{node.lineno} {node.value!r}")
    assert not found, "the core names stages: " + ", ".join(found)
