"""The paper's Full model and its Ablated variant (encode -> process -> decode, §3).

Encoder: one MLP per node set and per edge set. Processor: ``steps`` blocks with their own
parameters; each updates every edge set from the previous latents (eqs. 2-5), then the mesh,
object and liquid nodes (eqs. 6-8), all with residual connections. Decoder: an MLP on the liquid
latents to a normalized 3-D acceleration. The Ablated model drops the mesh nodes and their edges
and leaves object latents unchanged in the processor (``v_O' = v_O``).

The network knows no physics: it maps the graph's raw features, normalized by the statistics
stored in its buffers, to a normalized acceleration; :attr:`target` holds the output statistics.
"""

from __future__ import annotations

import torch
from torch import nn

from fluidmanip.graph.build import Graph
from fluidmanip.models.mlp import MLP, EdgeMLP, Normalizer, scatter_sum

NODE_DIMS = {"liquid": 15, "object": 32, "mesh": 17}
EDGE_DIMS = {"ll": 4, "ol": 8, "om": 4, "mo": 4}


class FullModel(nn.Module):
    """Args:
        latent: width of node / edge latents and MLP hidden layers (128 in the paper).
        steps: processor blocks P (10 in the paper).
        layers: hidden layers per MLP (2).
        mesh_nodes: use the mesh node set and om / mo edges (False: the Ablated model).
        update_objects: update object latents in the processor (the Ablated model does not).
        ol_dim: width of the liquid-object edge features (8, or 11 with surface velocities).
        liquid_dim: width of the liquid node features (15, or 12 with invariant features).
        ll_dim: width of the liquid-liquid edge features (4, or 7 with invariant features).
        split_first_layer: run edge MLPs with the split first layer (same output, fewer FLOPs).
        linear_skip: add to the decoded acceleration a linear map of each particle's normalized node features
            and of the sum of its normalized liquid-object edge features. Two relations the liquid leans on
            are linear in the inputs: a particle keeps its last acceleration while nothing changes, and one
            in contact with a moving wall takes the wall's coming displacement relative to its own. Through
            the latents' LayerNorms the deep path must rebuild such magnitudes; the skip carries them
            directly and leaves the rest (pressure, impacts) to the message passing. Zero at initialization.
    """

    def __init__(self, latent: int = 128, steps: int = 10, layers: int = 2, mesh_nodes: bool = True,
                 update_objects: bool = True, ol_dim: int = 8, split_first_layer: bool = True,
                 liquid_dim: int = NODE_DIMS["liquid"], ll_dim: int = EDGE_DIMS["ll"], linear_skip: bool = False):
        super().__init__()
        self.mesh_nodes = mesh_nodes
        self.update_objects = update_objects and mesh_nodes
        node_dims = dict(NODE_DIMS, liquid=liquid_dim)
        edge_dims = dict(EDGE_DIMS, ol=ol_dim, ll=ll_dim)
        if not mesh_nodes:
            del node_dims["mesh"], edge_dims["om"], edge_dims["mo"]
        self.node_sets, self.edge_sets = list(node_dims), list(edge_dims)
        self.in_norm = nn.ModuleDict({k: Normalizer(d) for k, d in {**node_dims, **edge_dims}.items()})
        self.target = Normalizer(3)
        self.node_enc = nn.ModuleDict({k: MLP(d, latent, latent, layers) for k, d in node_dims.items()})
        self.edge_enc = nn.ModuleDict({k: MLP(d, latent, latent, layers) for k, d in edge_dims.items()})
        self.blocks = nn.ModuleList()
        for k in range(steps):
            # Only the liquid latents are decoded, so updates that cannot reach them are not built:
            # object updates (and their mo edges) in the last block, mesh updates (and om edges) in the
            # last two. This changes no output, and every parameter gets a gradient (as DDP requires).
            left = steps - 1 - k
            parts = {"ll", "ol", "liquid"}
            if self.update_objects and left >= 1:
                parts |= {"mo", "object"}
            if mesh_nodes and left >= 2:
                parts |= {"om", "mesh"}
            blk = nn.ModuleDict({e: EdgeMLP(latent, latent, latent, latent, latent, layers, split_first_layer)
                                 for e in edge_dims if e in parts})
            blk["liquid"] = MLP(3 * latent, latent, latent, layers)
            for nset in ("mesh", "object"):
                if nset in parts:
                    blk[nset] = MLP(2 * latent, latent, latent, layers)
            self.blocks.append(blk)
        # Edge sets no block reads (om with fewer than three blocks) get no encoder either.
        self.edge_sets = [k for k in self.edge_sets if any(k in blk for blk in self.blocks)]
        for k in list(self.edge_enc):
            if k not in self.edge_sets:
                del self.edge_enc[k], self.in_norm[k]
        self.decoder = MLP(latent, 3, latent, layers, norm=False)
        self.skip = None
        if linear_skip:
            self.skip = nn.ModuleDict({"liquid": nn.Linear(liquid_dim, 3, bias=False), "ol": nn.Linear(ol_dim, 3, bias=False)})
            for lin in self.skip.values():
                nn.init.zeros_(lin.weight)

    def normalizer_inputs(self, g: Graph) -> dict[str, torch.Tensor]:
        """The raw feature matrix behind each input normalizer."""
        return {k: (g.nodes[k] if k in g.nodes else g.edges[k][2]) for k in self.in_norm}

    def forward(self, g: Graph) -> torch.Tensor:
        """Normalized accelerations ``[N, 3]`` of the liquid nodes of ``g``."""
        x_nodes = {k: self.in_norm[k](g.nodes[k]) for k in self.node_sets}
        x_edges = {k: self.in_norm[k](g.edges[k][2]) for k in self.edge_sets}
        v = {k: self.node_enc[k](x) for k, x in x_nodes.items()}
        e = {k: self.edge_enc[k](x) for k, x in x_edges.items()}
        idx = {k: g.edges[k][:2] for k in self.edge_sets}
        for blk in self.blocks:
            new_e = {}
            for k in self.edge_sets:
                if k in blk:
                    rset, sset = g.ends[k]
                    recv, send = idx[k]
                    new_e[k] = blk[k](e[k], v[rset], v[sset], recv, send)
            n_l = v["liquid"].shape[0]
            agg_l = torch.cat([v["liquid"], scatter_sum(new_e["ll"], idx["ll"][0], n_l),
                               scatter_sum(new_e["ol"], idx["ol"][0], n_l)], -1)
            updates = {"liquid": blk["liquid"](agg_l)}
            for nset, eset in (("mesh", "om"), ("object", "mo")):
                if nset in blk:
                    agg = scatter_sum(new_e[eset], idx[eset][0], v[nset].shape[0])
                    updates[nset] = blk[nset](torch.cat([v[nset], agg], -1))
            for k, u in updates.items():
                v[k] = v[k] + u
            for k, de in new_e.items():
                e[k] = e[k] + de
        out = self.decoder(v["liquid"])
        if self.skip is not None:
            n_l = out.shape[0]
            out = out + self.skip["liquid"](x_nodes["liquid"]) + scatter_sum(self.skip["ol"](x_edges["ol"]), idx["ol"][0], n_l)
        return out
