"""Graphs of the node-based baselines (the paper's appendix "Baseline model details").

One node set holds the liquid particles and the (oversampled) vertices of every object except
floors; it is stored as two named sets, ``liquid`` and ``mesh``, with the same feature layout so
that the networks can treat them as one. Node features ``[3H + 3 + 6H + 1]``:

* the last H velocities of the node (particles from positions, vertices from posed vertices);
* a one-hot node type: liquid, kinematic-object vertex, stationary-object vertex;
* the 6-DOF motion of the controlled (first kinematic) object: its linear and angular velocity per
  step, newest first, on every node (so the baselines can control one object only);
* the distance to the floor, clipped at ``r_object`` (the floor is not a node set).

Edges (``[x_s - x_r, |x_s - x_r|]`` features): ``ll`` liquid-liquid within ``r_liquid``; ``lm`` /
``ml`` liquid <- vertex and vertex <- liquid within ``r_object``; ``mm`` mesh connectivity (both
directions), for MGN* only. GNS treats ``ll``, ``lm``, ``ml`` as one edge set; MGN as two
(``ll`` and ``lm``/``ml``); MGN* adds ``mm`` to the second.
"""

from __future__ import annotations

import torch

from fluidmanip.geometry import torch_pose
from fluidmanip.geometry.oversample import mesh_edges
from fluidmanip.graph.build import Graph, SceneMeshes
from fluidmanip.graph.neighbors import radius_pairs

BASELINE_ENDS = {"ll": ("liquid", "liquid"), "lm": ("liquid", "mesh"), "ml": ("mesh", "liquid"), "mm": ("mesh", "mesh")}


def _rel(x_recv: torch.Tensor, x_send: torch.Tensor) -> torch.Tensor:
    d = x_send - x_recv
    return torch.cat([d, torch.linalg.norm(d, dim=-1, keepdim=True)], -1)


def build_baseline_graph(positions: torch.Tensor, poses: torch.Tensor, meshes: SceneMeshes, r_liquid: float,
                         r_object: float, mesh_edges_on: bool = False) -> Graph:
    """The baseline graph at frame t (same time convention and arguments as :func:`build_graph`)."""
    dtype, device = positions.dtype, positions.device
    h = positions.shape[0] - 1
    x = positions[-1]
    n = x.shape[0]
    vel = (positions[1:] - positions[:-1]).flip(0).permute(1, 0, 2).reshape(n, 3 * h)
    planes = meshes.planes if meshes.planes is not None else torch.zeros(meshes.num_objects, dtype=torch.bool)
    objs = [k for k in range(meshes.num_objects) if not bool(planes[k])]
    floors = [k for k in range(meshes.num_objects) if bool(planes[k])]
    kin = [k for k in objs if bool(meshes.kinematic[k])]

    # Control: the first kinematic object's motion, on every node.
    if kin:
        lin, ang = torch_pose.velocities(poses[:-1, kin[0]], poses[1:, kin[0]])
        control = torch.cat([lin, ang], -1).flip(0).reshape(6 * h)
    else:
        control = torch.zeros(6 * h, dtype=dtype, device=device)

    def floor_distance(p: torch.Tensor) -> torch.Tensor:
        if not floors:
            return torch.full((p.shape[0], 1), r_object, dtype=dtype, device=device)
        d = torch.stack([torch_pose.apply_inverse(poses[-1, k], p)[:, 2] for k in floors], -1).min(-1).values
        return d.clamp(max=r_object)[:, None]

    hist, types, faces, offset = [], [], [], 0
    for k in objs:
        hist.append(torch_pose.apply(poses[:, k:k + 1], meshes.vertices[k]))  # [H+1, K, 3]
        t = torch.zeros((meshes.vertices[k].shape[0], 3), dtype=dtype, device=device)
        t[:, 1 if bool(meshes.kinematic[k]) else 2] = 1.0
        types.append(t)
        faces.append(meshes.faces[k] + offset)
        offset += meshes.vertices[k].shape[0]
    if hist:
        mesh_hist = torch.cat(hist, 1)
        m = mesh_hist.shape[1]
        mvel = (mesh_hist[1:] - mesh_hist[:-1]).flip(0).permute(1, 0, 2).reshape(m, 3 * h)
        y = mesh_hist[-1]
        mesh_feat = torch.cat([mvel, torch.cat(types), control.expand(m, -1), floor_distance(y)], -1)
    else:
        y = torch.zeros((0, 3), dtype=dtype, device=device)
        mesh_feat = torch.zeros((0, 3 * h + 3 + 6 * h + 1), dtype=dtype, device=device)
    ltype = torch.zeros((n, 3), dtype=dtype, device=device)
    ltype[:, 0] = 1.0
    liquid = torch.cat([vel, ltype, control.expand(n, -1), floor_distance(x)], -1)

    r, s = radius_pairs(x, r_liquid)
    edges = {"ll": (r, s, _rel(x[r], x[s]))}
    r, s = radius_pairs(x, r_object, y)
    edges["lm"] = (r, s, _rel(x[r], y[s]))
    edges["ml"] = (s, r, _rel(y[s], x[r]))
    if mesh_edges_on and hist:
        e = torch.as_tensor(mesh_edges(torch.cat(faces).cpu().numpy()), device=device)
        a, b = torch.cat([e[:, 0], e[:, 1]]), torch.cat([e[:, 1], e[:, 0]])
        edges["mm"] = (a, b, _rel(y[a], y[b]))
    nodes = {"liquid": liquid, "mesh": mesh_feat}
    ends = {k: BASELINE_ENDS[k] for k in edges}
    return Graph(nodes, edges, {k: [v.shape[0]] for k, v in nodes.items()}, ends)


def oversampled_meshes(meshes: SceneMeshes, factor: float) -> SceneMeshes:
    """The same scene with every non-floor object's mesh oversampled ``factor`` times."""
    from fluidmanip.geometry.oversample import oversample

    arrays = []
    for k in range(meshes.num_objects):
        v, f = meshes.vertices[k].cpu().numpy(), meshes.faces[k].cpu().numpy()
        if meshes.planes is None or not bool(meshes.planes[k]):
            v, f = oversample(v, f, factor)
        arrays.append((v, f))
    return SceneMeshes.from_arrays(arrays, meshes.kinematic.cpu().numpy(), device=meshes.kinematic.device,
                                   dtype=meshes.vertices[0].dtype, planes=None if meshes.planes is None else meshes.planes.cpu().numpy())

