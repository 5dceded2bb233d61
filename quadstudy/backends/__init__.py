"""Registry of QP backends by name, like ``qpsolvers.solvers``: one module per backend, imported lazily.

Only the backend a case asks for is imported, so a proxsuite run never imports cvxpy.
"""

from __future__ import annotations

import importlib
import importlib.util

from quadstudy.backends.base import (
    STATUSES,
    USABLE,
    Backend,
    BackendError,
    QPResult,
    QPStructure,
)

#: name -> (module, class, the package it needs, how to install it)
REGISTRY: dict[str, tuple[str, str, str, str]] = {
    "proxsuite": ("quadstudy.backends.proxsuite_", "ProxsuiteBackend", "proxsuite", "pip install proxsuite"),
    "cvxpy": ("quadstudy.backends.cvxpy_", "CvxpyBackend", "cvxpy", "pip install cvxpy clarabel"),
    "daqp": (
        "quadstudy.backends.daqp_",
        "DaqpBackend",
        "daqp",
        "pip install '.[daqp]' in the quadstudy checkout",
    ),
}
DEFAULT_BACKEND = "proxsuite"


def available_backends() -> list[str]:
    """Names of the registered backends whose package is installed."""
    return [name for name, (_, _, package, _) in REGISTRY.items() if importlib.util.find_spec(package)]


#: The backend classes found so far, by name: every case asks for its own (a package search and an
#: import call, ~5 us).
LOADED: dict[str, type[Backend]] = {}


def backend_class(name: str) -> type[Backend]:
    """The backend class registered as ``name``; a clear error for unknown or uninstalled ones."""
    loaded = LOADED.get(name)
    if loaded is not None:
        return loaded
    if name not in REGISTRY:
        raise BackendError(f"unknown backend {name!r}; registered: {', '.join(REGISTRY)}")
    module_name, class_name, package, install = REGISTRY[name]
    if importlib.util.find_spec(package) is None:
        raise BackendError(f"backend {name!r} needs the package {package!r}: {install}")
    LOADED[name] = found = getattr(importlib.import_module(module_name), class_name)
    return found


def make_backend(name: str, structure: QPStructure, settings: dict | None = None) -> Backend:
    """A backend instance bound to one case's QP structure."""
    return backend_class(name)(structure, settings)


__all__ = [
    "STATUSES",
    "USABLE",
    "Backend",
    "BackendError",
    "QPResult",
    "QPStructure",
    "REGISTRY",
    "DEFAULT_BACKEND",
    "available_backends",
    "backend_class",
    "make_backend",
]
