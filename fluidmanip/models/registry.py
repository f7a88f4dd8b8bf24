"""Model variants by name: every variant is a configuration of a network class, never a copy."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from torch import nn

from fluidmanip.errors import ConfigError
from fluidmanip.models.full import FullModel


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


def get_variant(name: str) -> Variant:
    if name not in MODELS:
        raise ConfigError(f"unknown model {name!r}; choose one of {', '.join(MODELS)}")
    return MODELS[name]


def build_model(name: str, **kwargs) -> nn.Module:
    """The network of variant ``name``; ``kwargs`` are its size arguments (latent, steps, layers, ol_dim)."""
    return get_variant(name).build(**kwargs)
