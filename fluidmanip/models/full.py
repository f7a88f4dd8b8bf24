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

import math

import torch
from torch import nn

from fluidmanip.graph.build import Graph
from fluidmanip.models.mlp import MLP, EdgeMLP, Normalizer, scatter_sum

NODE_DIMS = {"liquid": 15, "object": 32, "mesh": 17}
EDGE_DIMS = {"ll": 4, "ol": 8, "om": 4, "mo": 4}
DRAG_OFFSET = 4.0
COULOMB_MU = 0.3
"""``wall_force: coulomb``: the friction coefficient at initialization."""
GATE_OFFSET = 4.0
"""``acceleration_skip_gate``: the gate is ``sigmoid(MLP(v_i) + GATE_OFFSET)``, so it starts open (0.98) and the skip
starts as it would without it."""
"""``bounded_drag``: ``k = sigmoid(delta - DRAG_OFFSET)``, so a decoder that starts near 0 starts with walls that drag at
about 2 % (sigmoid(0) = 0.5 would start every wall half sticky, and the liquid stayed in the tilted jug)."""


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
        pairwise: decode the liquid's acceleration as pair forces plus wall forces, so the liquid's internal
            forces cancel (Newton's third law) and a drop or a splash in flight falls at exactly the given
            gravity: ``a_i = sum_j (alpha_ij d_ij + beta_ij u_ij) + sum_k w_ik``, with ``d_ij`` the unit
            offset and ``u_ij`` the relative velocity of neighbour j (both reverse with the pair), scalars
            ``alpha, beta`` from an MLP of ``v_i + v_j`` and the pair's distance (the same for ij and ji),
            and ``w_ik`` from the latent of liquid-object edge ik. This is the form of the ground truth's
            position corrections (pressure along ``d_ij``, weighted by ``lambda_i + lambda_j``; XSPH
            viscosity along ``u_ij``). Needs the invariant ll features (``ll_dim`` 7); the node part of
            ``linear_skip`` (a per-particle term, which no pair cancels) is then left out.
        wall_force: with ``pairwise``, the form of ``w_ik``. ``"free"``: any vector the edge's latent decodes to.
            ``"normal"``: ``sigma (gamma n + delta_t u_t + delta_n u_n)``, ``n`` the unit normal from the wall
            to the particle (read off the offset to the closest point and the signed distance, so it also
            points out of the solid for a particle inside it), ``u_t`` / ``u_n`` the tangential and normal
            parts of the surface's coming displacement relative to the particle, scalars ``gamma, delta``
            from the latent and ``sigma`` the targets' mean standard deviation. A wall then pushes only
            along its normal and drags only against relative sliding: it cannot hold liquid still on a
            slope, as a free vector within the contact band (2.4 spacings, most of a small jug's liquid)
            can. Needs the invariant, signed ``ol`` features (``ol_dim`` 12); the ``ol`` part of
            ``linear_skip`` (a free vector) is then left out too.
        head_scaled: with ``pairwise``, the pressure terms grow with the liquid above: the last liquid feature must
            be the head ``h`` (``graph.build.liquid_head``, in layers), and a pair's ``alpha_ij = a_ij + b_ij (h_i +
            h_j) / 2`` and a wall's push (``gamma``, or the free vector) ``= c_ik + d_ik h_i``, each coefficient
            decoded. Hydrostatic pressure is the head's weight, so a jug's bottom must push about as many times
            harder than a surface particle needs as there are layers above it (about 17 target standard deviations
            under 7 layers); a decoder reaches that by a coefficient of order one, not by an output far outside
            the range its other outputs take.
        acceleration_skip: the number of acceleration lags at the head of the liquid features (invariant features:
            each particle's last ``a - g``, newest first, raw in m / frame^2) that a per-particle term
            ``sum_l w_l (a - g)_l`` reads, ``w_l`` one learned scalar per lag (start: ``acceleration_skip_init``; 0: off).
            Liquid at rest is held by a global balance of pressure that a few message-passing steps over a
            disordered packing cannot solve; the particle's own last acceleration already carries it. Scalars
            on the raw vectors, so the term turns with the liquid and vanishes in free fall (where every
            ``a - g`` is 0): a falling block still falls at exactly g.
        acceleration_skip_init: the weights' sum at initialization, spread evenly over the lags (0: every ``w_l``
            starts at 0). A sum of 1 carries liquid at rest; started at 0, the recipe's weights summed to about
            0.4 after 2500 steps (results/recipe/README.md, round 8).
        acceleration_skip_clip: with ``acceleration_skip``, the largest norm (m / frame^2, 0: no limit) of a lag as
            the skip reads it; longer lags are shortened to it, keeping their direction. Support at rest is one g
            and a pour's accelerations stay below it, but a landing decelerates a particle by 5-10 g in one frame:
            carried on by the lags, that kick returns every frame unless the network learns to cancel it, and a
            network that cancels its own past kicks rings (round 9 of results/recipe/README.md).
        acceleration_skip_gate: with ``acceleration_skip``, each particle's skip term is scaled by a gate in (0, 1)
            decoded from its latent (``GATE_OFFSET``), so the network can let a particle forget its last support at
            once, as liquid leaving a jug's lip does, instead of letting it fade by the lag weights over several
            frames. A lone drop's lags are 0, so it still falls at exactly g; a block's lags are its internal
            forces, which cancel over the block only while every particle keeps the same share of them, so a gated
            block's centre of mass may drift from g by the gates' differences.
        acceleration_skip_smooth: with ``acceleration_skip``, the skip reads each lag averaged over the particle and
            its liquid neighbours (``ll`` edges, equal weights) instead of the particle's own. A network's error
            in one frame is carried on by lag weights that sum to about 1, so particle-scale noise adds up frame
            after frame into random motion (the liquid boils and leaves a still jug); the support the lags carry is
            smooth across neighbours, the noise is not.
        wall_force ``"coulomb"``: the ``"normal"`` wall plus a tangential hold, a decoded vector's part along the
            surface, with hold and drag together no longer than ``mu`` times the push (``mu = softplus(.)``, one
            learned scalar, starting at ``COULOMB_MU``; no hold where the wall pulls). The ground truth's walls
            have Coulomb friction (``wall_friction``): a wall holds liquid on a slope only as hard as it presses on
            it, so a jug holds its liquid while it stands and lets it slide out once it turns.
        wall_barrier: with ``wall_force`` ``"normal"`` or ``"coulomb"``, a particle inside a wall's solid is also pushed
            out along the normal by ``k`` times its depth (m / frame^2 per m; ``k = softplus(.)``, one learned scalar
            starting at 1: out in about a frame, as the ground truth's collision step puts it back on the surface).
            The data never show a particle inside a wall, so a decoder has nothing to learn that push from; a
            still jug's bottom layer, pressed in by its neighbours, went on through (round 9).
        support_memory: the first of six liquid feature columns holding the support memory (``graph.memory``: a
            particle's last ``a - g`` split into pushes along its pairs, which cancel over the liquid, and along the
            walls' normals, turned with the walls; raw m / frame^2), added back as ``w_p pairs + w_w walls`` with
            two learned scalars starting at ``support_memory_init`` (None: off). It carries a resting liquid's
            support as ``acceleration_skip`` does, but as forces that only a wall can make add up to a weight: a
            jug that turns away from its liquid takes its push with it.
        bounded_drag: with ``wall_force`` ``"normal"`` or ``"coulomb"``, the drag coefficients pass through a sigmoid and act on the
            raw relative displacement: ``k_t u_t + k_n u_n`` with ``k_t, k_n`` in (0, 1) (``sigmoid(delta - DRAG_OFFSET)``). A passive wall then
            takes away at most the particle's whole motion relative to it, never reverses it; a drag above 1
            sends a particle back faster than it came, and above 2 the bounce grows every frame (a period-2
            instability of the explicit step).
    """

    def __init__(self, latent: int = 128, steps: int = 10, layers: int = 2, mesh_nodes: bool = True,
                 update_objects: bool = True, ol_dim: int = 8, split_first_layer: bool = True,
                 liquid_dim: int = NODE_DIMS["liquid"], ll_dim: int = EDGE_DIMS["ll"], linear_skip: bool = False,
                 pairwise: bool = False, wall_force: str = "free", head_scaled: bool = False,
                 acceleration_skip: int = 0, acceleration_skip_init: float = 0.0,
                 acceleration_skip_clip: float = 0.0, bounded_drag: bool = False,
                 acceleration_skip_gate: bool = False, acceleration_skip_smooth: bool = False,
                 wall_barrier: bool = False, support_memory: int | None = None, support_memory_init: float = 1.0):
        super().__init__()
        if support_memory is not None and not 0 <= support_memory <= liquid_dim - 6:
            raise ValueError(f"support_memory is the first of six liquid feature columns, in 0 .. {liquid_dim - 6}, "
                             f"got {support_memory}")
        self.memory_at = support_memory
        if wall_barrier and wall_force not in ("normal", "coulomb"):
            raise ValueError("wall_barrier pushes along the normal of normal walls; set wall_force 'normal' or 'coulomb'")
        if acceleration_skip_smooth and not acceleration_skip:
            raise ValueError("acceleration_skip_smooth smooths the lags of the acceleration skip; set acceleration_skip")
        self.acc_smooth = acceleration_skip_smooth
        if acceleration_skip_gate and not acceleration_skip:
            raise ValueError("acceleration_skip_gate gates the acceleration skip; set acceleration_skip")
        if acceleration_skip_clip and not acceleration_skip:
            raise ValueError("acceleration_skip_clip limits the lags of the acceleration skip; set acceleration_skip")
        if acceleration_skip_clip < 0:
            raise ValueError(f"acceleration_skip_clip must be at least 0, got {acceleration_skip_clip}")
        if bounded_drag and wall_force not in ("normal", "coulomb"):
            raise ValueError("bounded_drag bounds the drag of normal walls; set wall_force 'normal' or 'coulomb'")
        self.acc_clip = float(acceleration_skip_clip)
        self.bounded_drag = bounded_drag
        if acceleration_skip_init and not acceleration_skip:
            raise ValueError("acceleration_skip_init sets the weights of the acceleration skip; set acceleration_skip")
        if acceleration_skip < 0 or 3 * acceleration_skip > liquid_dim:
            raise ValueError(f"acceleration_skip must lie in 0 .. {liquid_dim // 3} (lags in the liquid features), "
                             f"got {acceleration_skip}")
        if head_scaled and not pairwise:
            raise ValueError("head_scaled scales the pair and wall forces of pairwise decoding; set pairwise")
        self.head_scaled = head_scaled
        if wall_force not in ("free", "normal", "coulomb"):
            raise ValueError(f"wall_force must be 'free', 'normal' or 'coulomb', got {wall_force!r}")
        if wall_force != "free" and not (pairwise and ol_dim == 12):
            raise ValueError(f"wall_force {wall_force!r} needs pairwise decoding and the invariant, signed liquid-object "
                             f"features (ol_dim 12), got pairwise={pairwise}, ol_dim {ol_dim}")
        self.wall_force = wall_force
        self.barrier = None
        if pairwise and ll_dim != 7:
            raise ValueError("pairwise decoding needs the invariant liquid-liquid features (ll_dim 7: offset, distance, "
                             f"relative velocity), got ll_dim {ll_dim}")
        self.pairwise = pairwise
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
        if pairwise:
            # (alpha, beta) of a pair; head_scaled: (a, b, beta)
            self.pair_decoder = MLP(latent + 1, 3 if head_scaled else 2, latent, layers, norm=False)
            # w_ik of a liquid-object edge ("normal": its gamma, delta_t, delta_n); head_scaled: the push's part
            # per layer of head follows it (free: 3 more components; normal: one more gamma)
            wall_out = 3 + (3 if wall_force == "free" else 1) * head_scaled + 3 * (wall_force == "coulomb")
            self.wall_decoder = MLP(latent, wall_out, latent, layers, norm=False)
            if wall_barrier:
                self.barrier = nn.Parameter(torch.tensor(math.log(math.expm1(1.0))))  # softplus = 1 / frame^2
            if wall_force == "coulomb":
                self.mu = nn.Parameter(torch.tensor(math.log(math.expm1(COULOMB_MU))))  # softplus(mu) = COULOMB_MU
        else:
            self.decoder = MLP(latent, 3, latent, layers, norm=False)
        self.skip = None
        if linear_skip:
            # "liquid" before "ol": the parameters' order is the optimizer state's order in checkpoints
            parts = {} if pairwise else {"liquid": nn.Linear(liquid_dim, 3, bias=False)}
            if wall_force == "free":
                parts["ol"] = nn.Linear(ol_dim, 3, bias=False)
            self.skip = nn.ModuleDict(parts)
            for lin in self.skip.values():
                nn.init.zeros_(lin.weight)
        self.acc_skip = None
        if acceleration_skip:
            self.acc_skip = nn.Parameter(torch.full((acceleration_skip,), acceleration_skip_init / acceleration_skip))
        self.skip_gate = MLP(latent, 1, latent, layers, norm=False) if acceleration_skip_gate else None
        self.memory = None
        if support_memory is not None:
            self.memory = nn.Parameter(torch.full((2,), float(support_memory_init)))  # the pairs' and the walls' weights

    def normalizer_inputs(self, g: Graph) -> dict[str, torch.Tensor]:
        """The raw feature matrix behind each input normalizer."""
        return {k: (g.nodes[k] if k in g.nodes else g.edges[k][2]) for k in self.in_norm}

    def forward(self, g: Graph, parts: dict | None = None) -> torch.Tensor:
        """Normalized accelerations ``[N, 3]`` of the liquid nodes of ``g``.

        ``parts``: a dict to fill with each term's share of the output as ``[N, 3]`` accelerations in m / frame^2
        (the output's own units, before the target's mean is added back): ``pairs``, ``walls`` (with normal or
        Coulomb walls split into ``push``, ``drag`` and ``hold``), ``skip`` (the acceleration lags), ``memory`` (``support_memory``), ``linear``
        (``linear_skip``) and ``mean`` (the constant shift); without pairwise decoding, ``decoder``. They sum to
        ``std * output``. The output is the same whether it is given or not."""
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
        n_l = v["liquid"].shape[0]
        if self.pairwise:
            walls = self.wall_decoder(e["ol"])
            if self.head_scaled:
                h = g.nodes["liquid"][idx["ol"][0], -1:]  # [E, 1] the receiving particle's head, in layers
                if self.wall_force == "free":  # the vector, then its part per layer of head
                    walls = walls[:, :3] + h * walls[:, 3:6]
                else:  # gamma's part per layer of head comes last
                    walls = torch.cat([walls[:, :1] + h * walls[:, -1:], walls[:, 1:-1]], -1)
            edge_parts = {} if parts is not None else None
            if self.wall_force != "free":
                walls = self._normal_walls(g, walls, edge_parts)
            pairs = self._pair_forces(g, v["liquid"], x_edges["ll"], idx["ll"])
            wall_sum = scatter_sum(walls, idx["ol"][0], n_l)
            # The sums above are accelerations in target standard deviations; the normalized target is
            # (a - mean) / std, so the mean enters as one constant shift (which no pair has to cancel).
            shift = -self.target.mean / self.target.std
            out = pairs + wall_sum + shift
            if parts is not None:
                std = self.target.std
                parts.update(pairs=pairs * std, walls=wall_sum * std, mean=(shift * std).expand(n_l, 3))
                for k, per_edge in edge_parts.items():
                    parts[k] = scatter_sum(per_edge, idx["ol"][0], n_l)
        else:
            out = self.decoder(v["liquid"])
            if parts is not None:
                parts["decoder"] = out * self.target.std
        if self.acc_skip is not None:
            lags = g.nodes["liquid"][:, :3 * self.acc_skip.numel()].reshape(n_l, -1, 3)  # [N, L, 3] raw a - g
            if self.acc_clip:
                lags = lags * (self.acc_clip / torch.linalg.norm(lags, dim=-1, keepdim=True).clamp_min(self.acc_clip))
            if self.acc_smooth:
                recv, send = g.edges["ll"][:2]
                flat = lags.reshape(n_l, -1)
                count = torch.ones(n_l, dtype=flat.dtype, device=flat.device).index_add_(0, recv, torch.ones_like(recv, dtype=flat.dtype))
                lags = (flat.index_add(0, recv, flat[send]) / count[:, None]).reshape(lags.shape)
            kept = torch.einsum("l,nlc->nc", self.acc_skip.to(lags.dtype), lags)  # [N, 3] m / frame^2
            if self.skip_gate is not None:
                kept = kept * torch.sigmoid(self.skip_gate(v["liquid"]) + GATE_OFFSET)
            out = out + kept / self.target.std
            if parts is not None:
                parts["skip"] = kept
        if self.memory is not None:
            mem = g.nodes["liquid"][:, self.memory_at:self.memory_at + 6]  # [N, 6] raw m / frame^2: pairs', walls'
            kept = self.memory[0] * mem[:, :3] + self.memory[1] * mem[:, 3:]
            out = out + kept / self.target.std
            if parts is not None:
                parts["memory"] = kept
        if self.skip is not None:
            linear = torch.zeros_like(out)
            if "liquid" in self.skip:
                linear = linear + self.skip["liquid"](x_nodes["liquid"])
            if "ol" in self.skip:
                linear = linear + scatter_sum(self.skip["ol"](x_edges["ol"]), idx["ol"][0], n_l)
            out = out + linear
            if parts is not None:
                parts["linear"] = linear * self.target.std
        return out

    def _normal_walls(self, g: Graph, coef: torch.Tensor, parts: dict | None = None) -> torch.Tensor:
        """``[E, 3]`` normalized wall forces ``sigma (gamma n + delta_t u_t + delta_n u_n) / std`` of the liquid-object
        edges from their decoded ``coef = (gamma, delta_t, delta_n)`` ``[E, 3]`` (see ``wall_force``); with
        ``bounded_drag`` ``(sigma gamma n + k_t u_t + k_n u_n) / std``, ``k = sigmoid(delta - DRAG_OFFSET)`` on the raw
        ``u``. ``"coulomb"``: ``coef`` ``[E, 6]`` adds a vector ``t`` whose part along the surface, ``sigma t_t``,
        joins the tangential drag, and the two together are shortened to at most ``mu max(sigma gamma, 0)``.
        ``parts``: filled with the edges' ``push``, ``drag`` and ``hold`` ``[E, 3]`` in m / frame^2 (a Coulomb wall's
        shortening is shared by its drag and hold in proportion)."""
        raw = g.edges["ol"][2]  # [c - p, c - com, |c - p|, |c - com|, coming relative displacement, signed distance]
        out_of_solid = torch.where(raw[:, 11:12] < 0, 1.0, -1.0).to(raw.dtype)  # inside: the way out is towards c
        n = out_of_solid * raw[:, :3] / raw[:, 6:7].clamp_min(1e-12)  # unit, from the wall into the liquid
        sigma = self.target.std.mean()
        # Everything is built in m / frame^2 in one isotropic scale and only then divided by the per-axis std, so a
        # normal force stays normal.
        if self.bounded_drag:
            u = raw[:, 8:11]  # raw m / frame: k = 1 gives the particle the surface's coming motion
            u_n = (u * n).sum(-1, keepdim=True) * n
            k = torch.sigmoid(coef[:, 1:3] - DRAG_OFFSET)
            drag_t, drag_n = k[:, :1] * (u - u_n), k[:, 1:2] * u_n
        else:
            u = raw[:, 8:11] / self.in_norm["ol"].std[8:11].mean()  # one scale for all axes keeps the split exact
            u_n = (u * n).sum(-1, keepdim=True) * n
            drag_t, drag_n = sigma * coef[:, 1:2] * (u - u_n), sigma * coef[:, 2:3] * u_n
        push = sigma * coef[:, :1]  # [E, 1] m / frame^2 along n
        if self.barrier is not None:
            push = push + torch.nn.functional.softplus(self.barrier) * torch.clamp(-raw[:, 11:12], min=0.0)
        tangential = drag_t
        hold = torch.zeros_like(drag_t)
        if self.wall_force == "coulomb":
            t = coef[:, 3:6]
            hold = sigma * (t - (t * n).sum(-1, keepdim=True) * n)
            tangential = tangential + hold
            limit = torch.nn.functional.softplus(self.mu) * push.clamp_min(0.0)
            length = torch.linalg.norm(tangential, dim=-1, keepdim=True)
            scale = torch.clamp(limit / length.clamp_min(1e-20), max=1.0)
            tangential, drag_t, hold = tangential * scale, drag_t * scale, hold * scale
        if parts is not None:
            parts.update(push=push * n, drag=drag_n + drag_t, hold=hold)
        return (push * n + drag_n + tangential) / self.target.std

    def _pair_forces(self, g: Graph, v: torch.Tensor, x_ll: torch.Tensor, idx: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:
        """``[N, 3]`` sums over each particle's neighbours of ``alpha_ij d_ij + beta_ij u_ij`` (antisymmetric in ij)."""
        recv, send = idx
        raw = g.edges["ll"][2]
        d = raw[:, :3] / raw[:, 3:4].clamp_min(1e-12)  # unit offset from i to j
        u = raw[:, 4:7] / self.in_norm["ll"].std[4:7]  # relative velocity of j, in its normalizer's units
        coef = self.pair_decoder(torch.cat([v[recv] + v[send], x_ll[:, 3:4]], -1))  # symmetric in i and j
        if self.head_scaled:
            head = g.nodes["liquid"][:, -1]
            hbar = 0.5 * (head[recv] + head[send])[:, None]  # symmetric too
            coef = torch.cat([coef[:, :1] + coef[:, 1:2] * hbar, coef[:, 2:]], -1)
        return scatter_sum(coef[:, :1] * d + coef[:, 1:] * u, recv, v.shape[0])
