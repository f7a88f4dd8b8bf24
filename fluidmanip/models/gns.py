"""The node-based baselines GNS, MGN and MGN* (the paper's appendix "Baseline model details").

One node set (particles and object vertices, stored as ``liquid`` and ``mesh`` with one feature
layout and one encoder) and edge *groups*: every edge type of a group shares its encoder and its
processor MLP. GNS has one group ``{ll, lm, ml}``; MGN has ``{ll}`` and ``{lm, ml}``; MGN* adds the
mesh connectivity ``mm`` to the second. Processor blocks update edges, then nodes from their own
latent and the per-group sums of incoming edges, with residuals; the decoder reads the liquid.
"""

from __future__ import annotations

import torch
from torch import nn

from fluidmanip.graph.build import Graph
from fluidmanip.models.mlp import MLP, EdgeMLP, Normalizer, scatter_sum

NODE_DIM = 49  # 3H velocities + 3 node types + 6H control + 1 floor distance, H = 5
EDGE_DIM = 4

GROUPS = {
    "gns": {"e": ("ll", "lm", "ml")},
    "mgn": {"l": ("ll",), "m": ("lm", "ml")},
    "mgn_star": {"l": ("ll",), "m": ("lm", "ml", "mm")},
}


class NodeBasedModel(nn.Module):
    """Args:
        groups: edge group name -> member edge types (see :data:`GROUPS`).
        latent, steps, layers: as :class:`fluidmanip.models.full.FullModel`.
    """

    def __init__(self, groups: dict[str, tuple[str, ...]], latent: int = 128, steps: int = 10, layers: int = 2,
                 split_first_layer: bool = True, ol_dim: int = 8):
        super().__init__()
        self.groups = {g: tuple(m) for g, m in groups.items()}
        self.group_of = {t: g for g, members in self.groups.items() for t in members}
        self.in_norm = nn.ModuleDict({"node": Normalizer(NODE_DIM), **{g: Normalizer(EDGE_DIM) for g in self.groups}})
        self.target = Normalizer(3)
        self.node_enc = MLP(NODE_DIM, latent, latent, layers)
        self.edge_enc = nn.ModuleDict({g: MLP(EDGE_DIM, latent, latent, layers) for g in self.groups})
        self.blocks = nn.ModuleList()
        for _ in range(steps):
            blk = nn.ModuleDict({g: EdgeMLP(latent, latent, latent, latent, latent, layers, split_first_layer) for g in self.groups})
            blk["node"] = MLP((1 + len(self.groups)) * latent, latent, latent, layers)
            self.blocks.append(blk)
        self.decoder = MLP(latent, 3, latent, layers, norm=False)

    def normalizer_inputs(self, g: Graph) -> dict[str, torch.Tensor]:
        out = {"node": torch.cat([g.nodes["liquid"], g.nodes["mesh"]])}
        for name, members in self.groups.items():
            out[name] = torch.cat([g.edges[t][2] for t in members if t in g.edges])
        return out

    def forward(self, g: Graph) -> torch.Tensor:
        v = {k: self.node_enc(self.in_norm["node"](g.nodes[k])) for k in ("liquid", "mesh")}
        types = [t for t in g.edges if t in self.group_of]
        e = {t: self.edge_enc[self.group_of[t]](self.in_norm[self.group_of[t]](g.edges[t][2])) for t in types}
        for blk in self.blocks:
            new_e = {}
            for t in types:
                rset, sset = g.ends[t]
                recv, send = g.edges[t][:2]
                new_e[t] = blk[self.group_of[t]](e[t], v[rset], v[sset], recv, send)
            updates = {}
            for nset in ("liquid", "mesh"):
                parts = [v[nset]]
                for name, members in self.groups.items():
                    agg = v[nset].new_zeros(v[nset].shape)
                    for t in members:
                        if t in new_e and g.ends[t][0] == nset:
                            agg = agg + scatter_sum(new_e[t], g.edges[t][0], v[nset].shape[0])
                    parts.append(agg)
                updates[nset] = blk["node"](torch.cat(parts, -1))
            for nset, u in updates.items():
                v[nset] = v[nset] + u
            for t, de in new_e.items():
                e[t] = e[t] + de
        return self.decoder(v["liquid"])
