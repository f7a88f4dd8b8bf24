"""Model variants by name: every variant is a configuration of a network class, never a copy."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from torch import nn

from fluidmanip.errors import ConfigError
from fluidmanip.models.full import FullModel
from fluidmanip.models.gns import GROUPS, NodeBasedModel


@dataclass(frozen=True)
class Variant:
    """A named model: the network factory and the graph it needs."""

    name: str
    description: str
    build: Callable[..., nn.Module]
    graph: dict = field(default_factory=dict)  # keyword arguments of graph building (mesh_nodes, surface_velocity, ...)


MODELS: dict[str, Variant] = {}


def register(variant: Variant) -> Variant:
    MODELS[variant.name] = variant
    return variant


register(Variant("full", "the paper's Full model (liquid, object and mesh nodes)",
                 lambda **kw: FullModel(mesh_nodes=True, update_objects=True, **kw), {"mesh_nodes": True}))
register(Variant("ablated", "the paper's Ablated model (no mesh nodes; object latents fixed)",
                 lambda **kw: FullModel(mesh_nodes=False, update_objects=False, **kw), {"mesh_nodes": False}))

_BASELINE_GRAPH = {"kind": "baseline", "oversample": 3.0}
register(Variant("gns", "GNS baseline: one node set (particles + oversampled vertices), one edge set",
                 lambda **kw: NodeBasedModel(GROUPS["gns"], **kw), {**_BASELINE_GRAPH, "mesh_edges": False}))
register(Variant("mgn", "MeshGraphNet baseline: liquid-liquid and liquid-vertex edge sets",
                 lambda **kw: NodeBasedModel(GROUPS["mgn"], **kw), {**_BASELINE_GRAPH, "mesh_edges": False}))
register(Variant("mgn_star", "MGN* baseline: MGN plus mesh-connectivity edges in the object edge set",
                 lambda **kw: NodeBasedModel(GROUPS["mgn_star"], **kw), {**_BASELINE_GRAPH, "mesh_edges": True}))


def get_variant(name: str) -> Variant:
    if name not in MODELS:
        raise ConfigError(f"unknown model {name!r}; choose one of {', '.join(MODELS)}")
    return MODELS[name]


def build_model(name: str, **kwargs) -> nn.Module:
    """The network of variant ``name``; ``kwargs`` are its size arguments (latent, steps, layers, ol_dim)."""
    return get_variant(name).build(**kwargs)
