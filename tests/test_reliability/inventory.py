"""The public API: every function named in ``__all__`` of jaxkin, its submodules,
jaxkin.mechanisms.*, impact and zmp (and their submodules), by defining module and name."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

PACKAGES = ("jaxkin", "impact", "zmp")


def public_modules() -> dict:
    """name -> module for every importable public (no ``_`` part) module of the packages."""
    mods = {}
    for pkg_name in PACKAGES:
        pkg = importlib.import_module(pkg_name)
        mods[pkg_name] = pkg
        for m in pkgutil.walk_packages(pkg.__path__, pkg_name + "."):
            if any(part.startswith("_") for part in m.name.split(".")):
                continue
            mods[m.name] = importlib.import_module(m.name)
    return mods


def _is_function(obj) -> bool:
    if inspect.isclass(obj) or inspect.ismodule(obj):
        return False
    return inspect.isfunction(obj) or (callable(obj) and hasattr(obj, "__wrapped__"))


def canonical(obj) -> str:
    """``module.qualname`` of the defining module (a re-export maps to the same name)."""
    fn = inspect.unwrap(obj)
    return f"{fn.__module__}.{fn.__qualname__}"


def public_functions() -> dict:
    """canonical name -> function, for every function in some public ``__all__``."""
    out = {}
    for mod in public_modules().values():
        for name in getattr(mod, "__all__", ()):
            obj = getattr(mod, name, None)
            if obj is not None and _is_function(obj):
                out.setdefault(canonical(obj), obj)
    return out
