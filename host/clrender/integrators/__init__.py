"""Integrators by renderer type.  Each class is imported when a scene of
its type is made, so that importing the registry (integrators/registry.py,
which the settings read) loads no integrator."""

import importlib

from ..errors import ClrenderError

# renderer.type -> (module of this package, class)
INTEGRATORS = {
    "direct": ("direct", "DirectIntegrator"),
    "polygonal": ("polygonal", "PolygonalIntegrator"),
}


def make_integrator(desc):
    kind = desc.renderer["type"]
    if kind not in INTEGRATORS:
        raise ClrenderError(f"renderer type {kind!r} is not available in this build",
                            desc.path, "renderer.type")
    module, name = INTEGRATORS[kind]
    return getattr(importlib.import_module(f".{module}", __name__), name)(desc)
