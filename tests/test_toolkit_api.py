"""The toolkit for stage authors is a documented API: every public name has a numpydoc
docstring whose Parameters match its signature, and docs/templates.md lists every one."""
from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import pytest

import skelframe_plugins.toolkit as toolkit

ROOT = Path(__file__).resolve().parents[1]
TEMPLATES_MD = ROOT / "docs" / "templates.md"

MODULES = sorted(m.name for m in pkgutil.iter_modules(toolkit.__path__) if not m.name.startswith("_"))


def _module(name):
    return importlib.import_module(f"{toolkit.__name__}.{name}")


def _public():
    """(module, name, object) for every name in each toolkit module's ``__all__``."""
    out = []
    for modname in MODULES:
        mod = _module(modname)
        for name in getattr(mod, "__all__", []):
            out.append((modname, name, getattr(mod, name, None)))
    return out


def _members():
    """(qualified name, object, kind) for every public name, and every public method and
    property of a public class; kind is ``class``, ``function``, ``method`` or ``property``."""
    out = []
    for modname, name, obj in _public():
        out.append((f"{modname}.{name}", obj, "class" if inspect.isclass(obj) else "function"))
        if inspect.isclass(obj):
            for attr, member in vars(obj).items():
                if attr.startswith("_"):
                    continue
                if isinstance(member, property):
                    out.append((f"{modname}.{name}.{attr}", member.fget, "property"))
                elif inspect.isfunction(member):
                    out.append((f"{modname}.{name}.{attr}", member, "method"))
    return out


MEMBERS = _members()


def _sections(doc: str) -> dict[str, list[str]]:
    """numpydoc sections: header -> its lines (a header is a line underlined with dashes)."""
    lines = inspect.cleandoc(doc).splitlines()
    out: dict[str, list[str]] = {}
    current = None
    i = 0
    while i < len(lines):
        if i + 1 < len(lines) and lines[i].strip() and re.fullmatch(r"-{3,}", lines[i + 1].strip()):
            current = lines[i].strip()
            out[current] = []
            i += 2
            continue
        if current is not None:
            out[current].append(lines[i])
        i += 1
    return out


def _documented_params(section: list[str]) -> list[str]:
    """Names of a Parameters section: its unindented ``name : type`` (or ``a, b : type``) lines."""
    names = []
    for line in section:
        if not line.strip() or line.startswith((" ", "\t")):
            continue
        head = line.split(" : ")[0]
        names.extend(n.strip().lstrip("*") for n in head.split(","))
    return names


def _signature_params(obj) -> list[str]:
    sig = inspect.signature(obj)
    return [p for p in sig.parameters if p not in ("self", "cls")]


def test_toolkit_version_is_major_dot_minor():
    assert re.fullmatch(r"\d+\.\d+", toolkit.TOOLKIT_VERSION), toolkit.TOOLKIT_VERSION


@pytest.mark.parametrize("modname", MODULES)
def test_all_lists_every_public_function_and_class(modname):
    mod = _module(modname)
    assert hasattr(mod, "__all__"), f"{mod.__name__} has no __all__"
    missing = [n for n in mod.__all__ if not hasattr(mod, n)]
    assert not missing, f"{mod.__name__}.__all__ names what the module does not have: {missing}"
    defined = sorted(n for n, obj in vars(mod).items()
                     if not n.startswith("_") and (inspect.isfunction(obj) or inspect.isclass(obj))
                     and obj.__module__ == mod.__name__)
    left_out = sorted(set(defined) - set(mod.__all__))
    assert not left_out, (f"{mod.__name__} defines public names that are not in its __all__: "
                          f"{left_out} (add them, or start their names with _)")


@pytest.mark.parametrize("qualname, obj, kind", MEMBERS, ids=[q for q, _, _ in MEMBERS])
def test_every_public_name_has_a_numpydoc_docstring(qualname, obj, kind):
    # a class's own docstring (a dataclass without one gets its signature as __doc__)
    doc = vars(obj).get("__doc__") if kind == "class" else obj.__doc__
    assert doc and doc.strip(), f"{qualname} has no docstring"
    lines = inspect.cleandoc(doc).splitlines()
    assert lines[0].strip(), f"{qualname}: the docstring does not start with a summary line"
    assert len(lines) == 1 or not lines[1].strip(), \
        f"{qualname}: the summary is more than one line (leave a blank line after it)"
    sections = _sections(doc)
    params = _signature_params(obj)
    if params:
        assert "Parameters" in sections, \
            f"{qualname} takes {', '.join(params)} but its docstring has no Parameters section"
        documented = _documented_params(sections["Parameters"])
        assert sorted(documented) == sorted(params), \
            f"{qualname}: its Parameters section documents {documented}, its signature takes {params}"
    if kind in ("function", "method") and inspect.signature(obj).return_annotation not in ("None", None):
        assert "Returns" in sections, f"{qualname} returns a value but its docstring has no Returns section"


def test_templates_md_lists_every_public_toolkit_name():
    text = TEMPLATES_MD.read_text(encoding="utf-8")
    rows = [line for line in text.splitlines() if line.startswith("|")]
    listed = set(re.findall(r"`skelframe_plugins\.toolkit\.(\w+)\.(\w+)", "\n".join(rows)))
    public = {(m, n) for m, n, _ in _public()}
    missing = sorted(f"skelframe_plugins.toolkit.{m}.{n}" for m, n in public - listed)
    assert not missing, f"docs/templates.md's toolkit table leaves out {missing}"
    stale = sorted(f"skelframe_plugins.toolkit.{m}.{n}" for m, n in listed - public)
    assert not stale, f"docs/templates.md's toolkit table lists names that are not public: {stale}"
    assert "skelframe_plugins.toolkit.TOOLKIT_VERSION" in text, \
        "docs/templates.md does not say that the toolkit is versioned by TOOLKIT_VERSION"


def _plain_signature(obj) -> str:
    """``(a, b, c=1)``: the signature without annotations, strings in double quotes."""
    parts = []
    for p in inspect.signature(obj).parameters.values():
        if p.default is inspect.Parameter.empty:
            parts.append(p.name)
        else:
            default = f'"{p.default}"' if isinstance(p.default, str) else repr(p.default)
            parts.append(f"{p.name}={default}")
    return f"({', '.join(parts)})"


def test_signatures_in_the_templates_md_table_are_the_real_ones():
    text = TEMPLATES_MD.read_text(encoding="utf-8")
    public = {(m, n): obj for m, n, obj in _public()}
    wrong = []
    for m, n, sig in re.findall(r"^\| `skelframe_plugins\.toolkit\.(\w+)\.(\w+)(\([^`]*\))`", text, re.M):
        real = _plain_signature(public[(m, n)]) if (m, n) in public else None
        if sig != real:
            wrong.append(f"{m}.{n}{sig} (the code says {real})")
    assert not wrong, f"docs/templates.md's toolkit table shows wrong signatures: {wrong}"
