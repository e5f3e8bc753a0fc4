"""The stage registry: every stage of every kind, found through pluggy entry points.

Built-in stages and a studio's stages are found the same way: modules listed in the
entry-point group ``skelframe`` of an installed distribution. ``SKELFRAME_BLOCK_PLUGINS``
(comma-separated entry-point names, e.g. ``field_harmonic``) keeps named plugins from loading.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import pluggy

from . import hookspecs
from .errors import ConfigError
from .stages import HOOKS, KINDS, Stage

__all__ = ["Registry", "StageInfo", "get_registry", "BLOCK_ENV", "ENTRY_POINT_GROUP"]

ENTRY_POINT_GROUP = "skelframe"
BLOCK_ENV = "SKELFRAME_BLOCK_PLUGINS"


@dataclass(frozen=True)
class StageInfo:
    """One registered stage: its class and where it came from."""

    kind: str
    name: str
    cls: type
    plugin: str          # entry-point (plugin) name
    source: str          # "built-in" or "<distribution> <version>"

    @property
    def description(self) -> str:
        return self.cls.description()

    @property
    def params(self) -> dict[str, Any]:
        return self.cls.param_defaults()


class Registry:
    """Stages by kind and name.

    Parameters
    ----------
    plugin_manager : pluggy.PluginManager, optional
        Defaults to one that loads the entry-point group ``skelframe``, minus the plugins
        named in ``SKELFRAME_BLOCK_PLUGINS``.
    """

    def __init__(self, plugin_manager: pluggy.PluginManager | None = None):
        self.pm = plugin_manager or _default_plugin_manager()
        self._stages: dict[str, dict[str, StageInfo]] = {k: {} for k in KINDS}
        self._collect()

    # -- building -----------------------------------------------------------------------
    def _collect(self) -> None:
        sources = getattr(self.pm, "skelframe_sources", {})
        for kind, hook_name in HOOKS.items():
            hook = getattr(self.pm.hook, hook_name)
            for impl in hook.get_hookimpls():
                plugin_name = self.pm.get_name(impl.plugin) or repr(impl.plugin)
                source = sources.get(plugin_name, "registered in-process")

                def register(cls, _kind=kind, _plugin=plugin_name, _source=source):
                    self._add(_kind, cls, _plugin, _source)

                impl.function(register=register)

    def _add(self, kind: str, cls: type, plugin: str, source: str) -> None:
        base = KINDS[kind]
        if not (isinstance(cls, type) and issubclass(cls, base)):
            raise ConfigError(f"plugin {plugin!r} registered {cls!r} as a {kind} stage, "
                              f"but it is not a subclass of {base.__name__}")
        if not cls.name:
            raise ConfigError(f"plugin {plugin!r}: {cls.__name__} has no name")
        if kind == "exporter":
            # the pipeline writes into ``outdir / filename``: an empty name would be the folder
            filename = getattr(cls, "filename", None)
            if (not isinstance(filename, str) or not filename.strip() or filename in (".", "..")
                    or "/" in filename or "\\" in filename):
                raise ConfigError(f"plugin {plugin!r}: exporter {cls.__name__} needs a class attribute "
                                  f"filename, the name of the file it writes in the output folder "
                                  f"(e.g. filename = \"{cls.name}.txt\"), got {filename!r}")
            default = getattr(cls, "default", None)
            if not isinstance(default, bool):
                raise ConfigError(f"plugin {plugin!r}: exporter {cls.__name__} has default = {default!r}; "
                                  f"it must be True (written when no formats are chosen) or False "
                                  f"(only when asked for, e.g. --export {cls.name})")
        old = self._stages[kind].get(cls.name)
        if old is not None and old.cls is not cls:
            raise ConfigError(f"{kind} stage {cls.name!r} is registered twice: by "
                              f"{old.plugin} ({old.source}) and {plugin} ({source}); block "
                              f"one with {BLOCK_ENV}")
        self._stages[kind][cls.name] = StageInfo(kind, cls.name, cls, plugin, source)

    def add_module(self, module: ModuleType, name: str | None = None) -> None:
        """Register an in-process plugin module (tests, notebooks) and collect its stages."""
        self.pm.register(module, name=name)
        self._stages = {k: {} for k in KINDS}
        self._collect()

    # -- queries ------------------------------------------------------------------------
    def kinds(self) -> list[str]:
        return list(KINDS)

    def names(self, kind: str) -> list[str]:
        self._check_kind(kind)
        return sorted(self._stages[kind])

    def infos(self, kind: str) -> list[StageInfo]:
        return [self._stages[kind][n] for n in self.names(kind)]

    def info(self, kind: str, name: str) -> StageInfo:
        self._check_kind(kind)
        try:
            return self._stages[kind][name]
        except KeyError:
            # repair and template also take the pipeline's own choices "auto" and "none"
            words = (["auto", "none"] if kind in ("repair", "template")
                     else ["none"] if kind == "skinning" else [])
            avail = ", ".join(words + self.names(kind)) or "none"
            raise ConfigError(f"unknown {kind} stage {name!r}; available: {avail}") from None

    def vertex_detector(self) -> str:
        """The name of the endpoint detector that takes user-given vertices (its class says
        ``takes_vertices``; the first by name if several), or a ConfigError if none is."""
        for name in self.names("endpoints"):
            if getattr(self.info("endpoints", name).cls, "takes_vertices", False):
                return name
        raise ConfigError("no installed endpoint detector takes given vertices (is the manual "
                          "detector blocked?); use endpoints.name = \"auto\"")

    def create(self, kind: str, name: str, params: dict | None = None) -> Stage:
        """Instantiate and validate a stage; unknown parameters are a ConfigError."""
        info = self.info(kind, name)
        params = dict(params or {})
        allowed = info.cls.param_names()
        unknown = sorted(set(params) - set(allowed))
        if unknown:
            raise ConfigError(
                f"unknown parameter{'s' if len(unknown) > 1 else ''} for {kind} stage "
                f"{name!r}: {', '.join(unknown)}; it takes: {', '.join(allowed) or 'none'}")
        try:
            stage = info.cls(**params)
        except TypeError as exc:
            raise ConfigError(f"{kind} stage {name!r}: {exc}") from None
        stage.validate()
        return stage

    def _check_kind(self, kind: str) -> None:
        if kind not in self._stages:
            raise ConfigError(f"unknown stage kind {kind!r}; kinds: {', '.join(KINDS)}")


def _default_plugin_manager() -> pluggy.PluginManager:
    """Load the entry-point group ourselves, so a broken plugin gets a clear message."""
    from importlib.metadata import entry_points

    pm = pluggy.PluginManager(ENTRY_POINT_GROUP)
    pm.add_hookspecs(hookspecs)
    blocked = {n.strip() for n in os.environ.get(BLOCK_ENV, "").split(",") if n.strip()}
    sources: dict[str, str] = {}
    eps = sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: (e.dist.name if e.dist else "", e.name))
    for ep in eps:
        if ep.name in blocked or pm.get_plugin(ep.name) is not None:
            continue
        dist = ep.dist.name if ep.dist else "unknown"
        try:
            module = ep.load()
        except Exception as exc:  # a third-party plugin that fails to import
            raise ConfigError(f"plugin {ep.name!r} from {dist} failed to load: "
                              f"{type(exc).__name__}: {exc} (block it with {BLOCK_ENV}={ep.name})") from None
        pm.register(module, name=ep.name)
        sources[ep.name] = "built-in" if dist == "skelframe" else f"{dist} {ep.dist.version}"
    pm.skelframe_sources = sources
    return pm


_REGISTRY: Registry | None = None


def get_registry(refresh: bool = False) -> Registry:
    """The process-wide registry, built on first use."""
    global _REGISTRY
    if _REGISTRY is None or refresh:
        _REGISTRY = Registry()
    return _REGISTRY
