"""Integrators by renderer type."""

from .direct import DirectIntegrator
from .polygonal import PolygonalIntegrator

INTEGRATORS = {
    "direct": DirectIntegrator,
    "polygonal": PolygonalIntegrator,
}


def make_integrator(desc):
    from ..errors import ClrenderError
    kind = desc.renderer["type"]
    if kind not in INTEGRATORS:
        raise ClrenderError(f"renderer type {kind!r} is not available in this build",
                            desc.path, "renderer.type")
    return INTEGRATORS[kind](desc)
