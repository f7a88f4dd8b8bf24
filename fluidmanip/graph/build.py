"""Graph building: a pure, parameter-free function of particle positions, object poses and meshes.

Node sets (§3 of the paper): liquid particles ``liquid`` [N], one virtual node per rigid object at
its centre of mass ``object`` [Q], and the surface vertices of every object ``mesh`` [M].
Edge sets, each ``(receivers, senders, features)``; a message flows from sender to receiver:

* ``ll``  liquid -> liquid, particles closer than ``r_liquid``: ``[x_s - x_r, |x_s - x_r|]``;
* ``ol``  object -> liquid, at most one per particle and object, when the closest surface point
  ``c`` is closer than ``r_object``: ``[c - p, c - p_o, |c - p|, |c - p_o|]`` (eq. 1), plus, with
  ``surface_velocity``, the velocity of the surface point at ``c`` relative to the particle's (per frame);
* ``om``  object -> its mesh vertices: ``[m - p_o, |m - p_o|]``; ``mo`` the reverse: ``[p_o - m, |.|]``.

Time convention: the state at frame t is the particle positions ``x[t-5..t]`` and the object poses
``u[t-4..t+1]``: the objects' poses at t+1 are the control that moves the liquid from t to t+1, so
object geometry (closest points, vertices) is taken at t+1 and the object velocity history ends
with the step t -> t+1. Velocities are displacements per frame (metres / frame, rad / frame).

Node features: liquid ``[N, 3H]`` (the last H = 5 velocities, newest first); mesh ``[M, 3H + 2]``
(vertex velocities, then the one-hot kinematic / stationary type of its object); object
``[Q, 6H + 2]`` (linear and angular velocity per step, newest first, then the one-hot type).

Gradients flow from every feature to the particle positions and the object poses: the BVH picks
the closest face and barycentric weights (a discrete choice, held fixed), and the closest point is
rebuilt in torch from the posed vertices.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from fluidmanip.geometry import torch_pose
from fluidmanip.geometry.query import BodyMesh, closest_faces, crossing_faces
from fluidmanip.graph.memory import support_memory as support_memory_of
from fluidmanip.graph.neighbors import radius_pairs, warp_device

HISTORY = 5

EDGE_TYPES = ("ll", "ol", "om", "mo")
EDGE_NODES = {"ll": ("liquid", "liquid"), "ol": ("liquid", "object"), "om": ("mesh", "object"), "mo": ("object", "mesh")}
"""Edge type -> (receiver node set, sender node set) of our graphs."""


@dataclass(eq=False)
class SceneMeshes:
    """Static per-scene object data on one device.

    Attributes:
        vertices: per object ``[K_i, 3]`` body-frame vertices (m).
        faces: per object ``[F_i, 3]`` int64.
        kinematic: ``[Q]`` bool.
        com: ``[Q, 3]`` body-frame centres of mass (volume centroids).
        bodies: per object a Warp BVH (:class:`BodyMesh`) on the same device.
    """

    vertices: list[torch.Tensor]
    faces: list[torch.Tensor]
    kinematic: torch.Tensor
    com: torch.Tensor
    bodies: list[BodyMesh] = field(repr=False)
    planes: torch.Tensor | None = None  # [Q] bool: floors (the baselines use a floor-distance feature instead)

    @classmethod
    def from_arrays(cls, meshes: list[tuple[np.ndarray, np.ndarray]], kinematic, device="cpu", dtype=torch.float32,
                    planes=None):
        import trimesh

        device = torch.device(device)
        verts, faces, coms, bodies = [], [], [], []
        for v, f in meshes:
            m = trimesh.Trimesh(np.asarray(v, np.float64), np.asarray(f), process=False)
            com = m.center_mass if m.is_volume else m.vertices.mean(0)
            verts.append(torch.as_tensor(np.asarray(v), dtype=dtype, device=device))
            faces.append(torch.as_tensor(np.asarray(f), dtype=torch.int64, device=device))
            coms.append(torch.as_tensor(com, dtype=dtype, device=device))
            bodies.append(BodyMesh(v, f, device=warp_device(device)))
        com = torch.stack(coms) if coms else torch.zeros((0, 3), dtype=dtype, device=device)
        planes = torch.zeros(len(verts), dtype=torch.bool, device=device) if planes is None else \
            torch.as_tensor(np.asarray(planes, bool), device=device)
        return cls(verts, faces, torch.as_tensor(np.asarray(kinematic, bool), device=device), com, bodies, planes)

    @property
    def num_objects(self) -> int:
        return len(self.vertices)


@dataclass(eq=False)
class Graph:
    """A (possibly batched) input graph.

    Attributes:
        nodes: ``{"liquid": [N, F_l], "object": [Q, F_o], "mesh": [M, F_m]}`` features.
        edges: ``{type: (receivers [E], senders [E], features [E, F_e])}`` for the types in ``EDGE_TYPES``.
        sizes: ``{"liquid": [...], "object": [...], "mesh": [...]}`` node counts per member graph.
    """

    nodes: dict[str, torch.Tensor]
    edges: dict[str, tuple[torch.Tensor, torch.Tensor, torch.Tensor]]
    sizes: dict[str, list[int]]
    ends: dict[str, tuple[str, str]] = field(default_factory=lambda: dict(EDGE_NODES))  # edge type -> (receiver set, sender set)

    @property
    def num_liquid(self) -> int:
        return self.nodes["liquid"].shape[0]


def _one_hot(kinematic: torch.Tensor, dtype) -> torch.Tensor:
    return torch.stack([kinematic, ~kinematic], -1).to(dtype)


def _with_norm(d: torch.Tensor) -> torch.Tensor:
    return torch.cat([d, torch.linalg.norm(d, dim=-1, keepdim=True)], -1)


def closest_on_feature(p: torch.Tensor, tri: torch.Tensor, uv: torch.Tensor, tol: float = 1e-5) -> torch.Tensor:
    """Closest point to ``p`` ``[E, 3]`` on the face, edge or vertex of triangles ``tri`` ``[E, 3, 3]`` that the
    BVH's barycentric weights ``uv`` ``[E, 2]`` (weights of vertices 0 and 1) select.

    The selection (which feature) is the discrete choice and stays fixed; the point itself is an exact,
    differentiable projection of ``p`` onto that feature, so its gradients with respect to both the
    particle and the posed vertices agree with finite differences wherever the choice does not change.
    """
    w = torch.stack([uv[:, 0], uv[:, 1], 1.0 - uv[:, 0] - uv[:, 1]], -1)
    zero = w < tol
    nz = zero.sum(-1)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    n = torch.linalg.cross(b - a, c - a, dim=-1)
    n = n / torch.linalg.norm(n, dim=-1, keepdim=True).clamp_min(1e-30)
    on_face = p - n * ((p - a) * n).sum(-1, keepdim=True)
    # On an edge: the two vertices whose weights are not zero; with vertex k's weight zero they are k+1, k+2.
    k = torch.argmax(zero.to(torch.int64), -1)
    idx = torch.arange(p.shape[0], device=p.device)
    e0, e1 = tri[idx, (k + 1) % 3], tri[idx, (k + 2) % 3]
    d = e1 - e0
    t = ((p - e0) * d).sum(-1, keepdim=True) / (d * d).sum(-1, keepdim=True).clamp_min(1e-30)
    on_edge = e0 + t.clamp(0.0, 1.0) * d
    vertex = tri[idx, torch.argmax(w, -1)]
    return torch.where((nz == 0)[:, None], on_face, torch.where((nz == 1)[:, None], on_edge, vertex))


def surface_points(meshes: SceneMeshes, k: int, pose: torch.Tensor, p: torch.Tensor, face: torch.Tensor,
                   uv: torch.Tensor) -> torch.Tensor:
    """``[E, 3]`` world closest points to ``p`` ``[E, 3]`` on object ``k`` of ``meshes`` posed at ``pose`` ``[7]``, on
    the faces ``face`` ``[E]`` and features ``uv`` ``[E, 2]`` that :func:`closest_faces` picked
    (:func:`closest_on_feature`; differentiable in ``p`` and ``pose``)."""
    tri = torch_pose.apply(pose, meshes.vertices[k][meshes.faces[k][face]])  # [E, 3, 3] world
    return closest_on_feature(p, tri, uv)


def entry_points(meshes: SceneMeshes, k: int, positions: torch.Tensor, poses: torch.Tensor, pose_geo: torch.Tensor,
                 hit: torch.Tensor, c: torch.Tensor, inside: torch.Tensor) -> torch.Tensor:
    """``[E, 3]`` the wall points of the liquid-object edges ``hit`` ``[E]`` of object ``k``: ``c`` (the nearest points,
    world), except for a particle inside the solid whose body-relative path entered it through a front face, within
    the history (``positions`` ``[H + 1, N, 3]`` at t-H .. t, ``poses`` ``[H + 1, Q, 7]`` at t-H+1 .. t+1; newest
    crossing first), while its nearest face points the other way (their normals' dot product below 0): it is past
    the middle of a thin wall. Its point is then its projection onto the plane of the entry face, posed at
    ``pose_geo`` ``[7]`` (differentiable in the positions and the pose), so the way out is back the way it came.
    The ground truth's continuous collision check knows that side the same way."""
    sel = torch.nonzero(inside).squeeze(1)
    h = positions.shape[0] - 1
    if sel.numel() == 0 or h < 2:
        return c
    face = torch.full((sel.numel(),), -1, dtype=torch.int64, device=c.device)
    for j in range(h - 1):  # the segment t-j-1 -> t-j, the body at its poses
        todo = torch.nonzero(face < 0).squeeze(1)
        if todo.numel() == 0:
            break
        idx = hit[sel[todo]]
        found = crossing_faces(meshes.bodies[k], poses[-3 - j, k], poses[-2 - j, k], positions[-2 - j][idx], positions[-1 - j][idx])
        face[todo] = torch.where(found >= 0, found, face[todo])
    entered = torch.nonzero(face >= 0).squeeze(1)
    if entered.numel() == 0:
        return c
    rows = sel[entered]
    tri = torch_pose.apply(pose_geo, meshes.vertices[k][meshes.faces[k][face[entered]]])  # [M, 3, 3] world
    n = torch.linalg.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n = n / torch.linalg.norm(n, dim=-1, keepdim=True).clamp_min(1e-20)  # the entry face's outward normal
    p = positions[-1][hit[rows]]
    behind = ((p - tri[:, 0]) * n).sum(-1)  # < 0: behind the entry face's plane
    flipped = ((c[rows] - p) * n).sum(-1) < 0  # the nearest face's way out points away from the entry face
    use = torch.nonzero(flipped & (behind < 0)).squeeze(1)
    if use.numel() == 0:
        return c
    c = c.clone()
    c[rows[use]] = p[use] - behind[use, None] * n[use]
    return c


def build_graph(
    positions: torch.Tensor,
    poses: torch.Tensor,
    meshes: SceneMeshes,
    r_liquid: float,
    r_object: float,
    mesh_nodes: bool = True,
    surface_velocity: bool = False,
    invariant: bool = False,
    contact_growth: bool = False,
    gravity: torch.Tensor | None = None,
    density_rest: float | None = None,
    signed_walls: bool = False,
    floor_catch: bool = False,
    acceleration_lags: int | None = None,
    head_radius: float | None = None,
    head_norm: float = 1.0,
    support_memory: bool = False,
    memory_clip: float = 0.0,
    memory_lags: int = 1,
    memory_smooth: bool = False,
    wall_entry: bool = False,
) -> Graph:
    """The input graph of one scene at frame t.

    Args:
        positions: ``[H + 1, N, 3]`` particle positions at frames t-H .. t (oldest first), world, m.
        poses: ``[H + 1, Q, 7]`` object poses at frames t-H+1 .. t+1 (oldest first).
        meshes: the scene's static object data (same device).
        r_liquid: liquid-liquid connectivity radius (m).
        r_object: liquid-object connectivity radius (m), on the particle-to-surface distance.
        mesh_nodes: build the mesh node set and the om / mo edges (the Full model); False gives the
            Ablated model's graph (mesh nodes and edges empty).
        surface_velocity: append the closest surface point's velocity relative to the particle to ``ol``.
        invariant: Galilean-invariant liquid features: instead of the H absolute velocities, the H - 1
            accelerations ``[N, 3(H - 1)]`` (newest first, minus ``gravity`` when given), and the
            senders' velocity relative to the receiver over the last step appended to ``ll``
            ``[E, 7]``; ``ol`` geometry is taken at the objects' poses at t (not t+1), with the coming
            displacement of the surface point relative to the particle's last one appended ``[E, 11]``.
            No liquid-side feature then depends on a uniform velocity of the whole scene.
        contact_growth: the liquid-object radius of a particle grows by its last displacement relative
            to the world (``r_object + |x_t - x_{t-1}|``), so a fast particle meets a wall's contact
            band before it can jump across it.
        gravity: ``[3]`` gravity per frame squared (m / frame^2), subtracted from ``invariant`` accelerations.
        density_rest: when given, a last liquid feature ``rho / density_rest - 1`` with the kernel density
            ``rho_i = sum_j (1 - |x_ij|^2 / r_liquid^2)^3`` over the particle and its ll neighbours (see
            :func:`lattice_density`): the compression that pressure answers to, read off positions.
        signed_walls: append to ``ol`` the particle's signed distance to the surface (m, negative inside the
            object's solid): ``c - p`` alone looks the same just in front of a wall and just behind it, so
            a particle that has entered a wall could not tell which way is out.
        floor_catch: a particle below a floor's top face (a plane object, ``meshes.planes``) has an ``ol`` edge
            to that floor whatever its depth: the edge's closest point is the particle's projection onto the
            top face, and its geometry is that of a particle at most ``r_object`` deep (the offset to the
            surface capped at ``r_object`` along the face normal, the signed distance at ``-r_object``). A
            particle that once passed the contact band would otherwise see nothing of the floor and fall
            forever; the cap keeps its features within the range of a wall contact.
        acceleration_lags: with ``invariant``, keep only the newest this many accelerations ``[N, 3 k]``
            (None: all H - 1). At 0 a particle sees its motion only relative to its neighbours (``ll``) and
            the walls (``ol``): a lone drop's features are then empty, so its predicted acceleration is
            the same whatever it did before, and an acceleration cannot feed on its own history.
        head_radius: with ``gravity``, a last liquid feature: the liquid above each particle, in layers (see
            :func:`liquid_head`), with columns of this radius (m) and ``head_norm`` the column weight of one
            lattice layer. The hydrostatic pressure a particle must bear grows with it, and no neighbourhood of a
            few spacings shows it: the ground truth's resting liquid is not measurably denser at the bottom.
        support_memory: with ``invariant`` and ``gravity``, six liquid features after the accelerations: the newest
            ``a - g`` split into pushes along the pairs and the walls' normals of frame t-1, the walls' applied along
            their normals at t (:func:`fluidmanip.graph.memory.support_memory`; pairs' part, then walls'), m / frame^2.
        memory_clip: the longest ``a - g`` the support memory reads (m / frame^2; 0: no limit).
        memory_lags: the support memory reads the mean of the newest this many ``a - g`` (1 .. H - 1).
        memory_smooth: the support memory weights each pair by a kernel of its distance at t-1 and t
            (:func:`fluidmanip.graph.memory.pair_weight`), so it is continuous as pairs enter and leave ``r_liquid``.
        wall_entry: a particle inside a mesh's solid whose nearest face looks away from the face it entered through
            (within the history) meets the wall at that face instead (:func:`entry_points`): a wall thinner than a
            particle's excursion otherwise shows a particle past its middle the way out on the far side.
    """
    dtype, device = positions.dtype, positions.device
    h = positions.shape[0] - 1
    q = meshes.num_objects
    x = positions[-1]
    vel = positions[1:] - positions[:-1]  # [H, N, 3], oldest first
    recv, send = radius_pairs(x, r_liquid)
    if invariant:
        acc = vel[1:] - vel[:-1]  # [H - 1, N, 3]
        if gravity is not None:
            acc = acc - gravity.to(dtype)
        liquid = acc.flip(0).permute(1, 0, 2).reshape(x.shape[0], 3 * (h - 1))
        if acceleration_lags is not None:
            liquid = liquid[:, :3 * acceleration_lags]  # the newest lags (newest first)
        ll = (recv, send, torch.cat([_with_norm(x[send] - x[recv]), vel[-1, send] - vel[-1, recv]], -1))
        surface_velocity = True
    else:
        liquid = vel.flip(0).permute(1, 0, 2).reshape(x.shape[0], 3 * h)
        ll = (recv, send, _with_norm(x[send] - x[recv]))
    if density_rest is not None:
        r2 = ((x[send] - x[recv]) ** 2).sum(-1) / (r_liquid * r_liquid)
        rho = 1.0 + scatter_add_1d(torch.clamp(1.0 - r2, min=0.0) ** 3, recv, x.shape[0])
        liquid = torch.cat([liquid, (rho / density_rest - 1.0)[:, None]], -1)
    if head_radius is not None:
        if gravity is None:
            raise ValueError("head_radius needs the given gravity (its direction is 'down')")
        liquid = torch.cat([liquid, liquid_head(x, gravity.to(dtype), head_radius, head_norm)[:, None]], -1)
    reach = torch.linalg.norm(vel[-1], dim=-1) if contact_growth else None

    pose_now = poses[-1]  # [Q, 7], pose at t+1
    com_world = torch_pose.apply(pose_now, meshes.com) if q else torch.zeros((0, 3), dtype=dtype, device=device)
    lin, ang = torch_pose.velocities(poses[:-1], poses[1:])  # [H, Q, 3] each
    kin = _one_hot(meshes.kinematic, dtype)
    if q:
        obj_vel = torch.cat([lin, ang], -1).flip(0).permute(1, 0, 2).reshape(q, 6 * h)
        obj_feat = torch.cat([obj_vel, kin], -1)
    else:
        obj_feat = torch.zeros((0, 6 * h + 2), dtype=dtype, device=device)

    ol_recv, ol_send, ol_feat, ol_inside = [], [], [], []
    r_query = r_object + (float(reach.detach().max()) if reach is not None and reach.numel() else 0.0)
    # Invariant features meet the particles (frame t) with the objects at t, so a uniform motion of
    # everything changes no distance; the objects' coming step is in the surface velocity.
    pose_geo = poses[-2] if invariant and poses.shape[0] > 1 else pose_now
    com_geo = torch_pose.apply(pose_geo, meshes.com) if q else com_world
    planes = meshes.planes if floor_catch and meshes.planes is not None else None

    def edge_features(k: int, hit: torch.Tensor, p: torch.Tensor, c: torch.Tensor, inside: torch.Tensor) -> torch.Tensor:
        """``ol`` features of particles ``hit`` (at ``p`` ``[E, 3]``, world) meeting object ``k`` at ``c``."""
        gap = torch.linalg.norm(c - p, dim=-1, keepdim=True)
        feats = [c - p, c - com_geo[k], gap, torch.linalg.norm(c - com_geo[k], dim=-1, keepdim=True)]
        if invariant:
            # The coming displacement (t -> t+1) of the material surface point at c, relative to the
            # particle's last one.
            c_next = torch_pose.apply(pose_now[k], torch_pose.apply_inverse(pose_geo[k], c))
            feats.append((c_next - c) - vel[-1, hit])
        elif surface_velocity:
            # The displacement over the last step of the material surface point now at c (exactly the
            # rigid motion v + w x r for small rotations), relative to the particle's own last one.
            c_prev = torch_pose.apply(poses[-2, k], torch_pose.apply_inverse(pose_now[k], c))
            feats.append((c - c_prev) - vel[-1, hit])
        if signed_walls:
            # The query's sign (inside / outside) is a discrete choice; the magnitude keeps its gradients.
            feats.append(torch.where(inside[:, None], -gap, gap))
        return torch.cat(feats, -1)

    for k in range(q):
        face, uv, dist = closest_faces(meshes.bodies[k], pose_geo[k], x, r_query)
        found = face >= 0
        if reach is not None:
            found = found & (torch.as_tensor(dist, dtype=dtype, device=device) < r_object + reach.detach())
        hit = torch.nonzero(found).squeeze(1)
        if hit.numel():
            c = surface_points(meshes, k, pose_geo[k], x[hit], face[hit], uv[hit])
            inside = torch.as_tensor(dist, device=device)[hit] < 0
            if wall_entry:
                c = entry_points(meshes, k, positions, poses, pose_geo[k], hit, c, inside)
            ol_recv.append(hit)
            ol_send.append(torch.full_like(hit, k))
            ol_feat.append(edge_features(k, hit, x[hit], c, inside))
            ol_inside.append(inside)
        if planes is not None and bool(planes[k]):
            # The floor's top face: the plane through its highest body-frame vertex, normal body +z.
            up = torch.zeros(3, dtype=dtype, device=device)
            up[2] = 1.0
            top = torch_pose.apply(pose_geo[k], up * meshes.vertices[k][:, 2].max())
            normal = torch_pose.quat_rotate(pose_geo[k, 3:], up)
            height = ((x - top) * normal).sum(-1)  # [N] signed height above the top face
            deep = torch.nonzero((height.detach() < 0) & ~found).squeeze(1)
            if deep.numel():
                c = x[deep] - height[deep, None] * normal  # the projection onto the top face
                depth = torch.clamp(-height[deep, None], max=r_object)
                ol_recv.append(deep)
                ol_send.append(torch.full_like(deep, k))
                ol_feat.append(edge_features(k, deep, c - depth * normal, c, torch.ones_like(deep, dtype=torch.bool)))
                ol_inside.append(torch.ones_like(deep, dtype=torch.bool))
    f_ol = 8 + (3 if surface_velocity else 0) + (1 if signed_walls else 0)
    if ol_recv:
        ol = (torch.cat(ol_recv), torch.cat(ol_send), torch.cat(ol_feat))
    else:
        ol = (torch.zeros(0, dtype=torch.int64, device=device),) * 2 + (torch.zeros((0, f_ol), dtype=dtype, device=device),)
    if support_memory:
        if not invariant or gravity is None or h < 2:
            raise ValueError("support_memory splits the newest a - g of the invariant features; set invariant and gravity")
        if not 1 <= memory_lags <= h - 1:
            raise ValueError(f"memory_lags must lie in 1 .. {h - 1} (the accelerations of the history), got {memory_lags}")
        inside = torch.cat(ol_inside) if ol_inside else torch.zeros(0, dtype=torch.bool, device=device)
        offset = ol[2][:, :3]  # c - p
        n_now = torch.where(inside[:, None], 1.0, -1.0).to(dtype) * offset / ol[2][:, 6:7].clamp_min(1e-12)
        q_now, q_prev = poses[-2, ol[1], 3:], poses[-3, ol[1], 3:]  # the objects at t and t-1
        n_prev = torch_pose.quat_rotate(q_prev, torch_pose.quat_rotate(torch_pose.quat_conj(q_now), n_now))
        mem = support_memory_of(positions[-2], acc[-memory_lags:], recv, send, n_now, n_prev, ol[0], memory_clip,
                                x_now=x if memory_smooth else None, smooth_radius=r_liquid if memory_smooth else 0.0)
        k = 3 * (h - 1 if acceleration_lags is None else acceleration_lags)  # after the accelerations
        liquid = torch.cat([liquid[:, :k], mem, liquid[:, k:]], -1)

    empty_idx = torch.zeros(0, dtype=torch.int64, device=device)
    if mesh_nodes and q:
        mesh_hist = torch.cat([torch_pose.apply(poses[:, k:k + 1], meshes.vertices[k]) for k in range(q)], 1)  # [H+1, M, 3]
        mvel = mesh_hist[1:] - mesh_hist[:-1]
        owner = torch.cat([torch.full((len(v),), k, dtype=torch.int64, device=device) for k, v in enumerate(meshes.vertices)])
        mesh_feat = torch.cat([mvel.flip(0).permute(1, 0, 2).reshape(-1, 3 * h), kin[owner]], -1)
        m_idx = torch.arange(owner.numel(), device=device)
        rel = mesh_hist[-1] - com_world[owner]
        om = (m_idx, owner, _with_norm(rel))
        mo = (owner, m_idx, _with_norm(-rel))
    else:
        mesh_feat = torch.zeros((0, 3 * h + 2), dtype=dtype, device=device)
        om = mo = (empty_idx, empty_idx, torch.zeros((0, 4), dtype=dtype, device=device))
    nodes = {"liquid": liquid, "object": obj_feat, "mesh": mesh_feat}
    return Graph(nodes, {"ll": ll, "ol": ol, "om": om, "mo": mo},
                 {k: [v.shape[0]] for k, v in nodes.items()})


def liquid_head(x: torch.Tensor, gravity: torch.Tensor, radius: float, norm: float) -> torch.Tensor:
    """``[N]`` the liquid above each particle of ``x`` ``[N, 3]`` (m), in lattice layers: the sum over particles j of
    ``(1 - r_perp^2 / radius^2)^2`` (their distance ``r_perp`` from i's vertical axis, against ``gravity`` ``[3]``)
    times a ramp from 0 at i's height to 1 half a radius above it, divided by ``norm``. Continuous in the
    positions (the ramp, not a step), the same under translations and turns about the vertical.

    Only the pairs within ``radius`` of each other's vertical axis count, so they are found by a radius search
    on the positions projected onto the horizontal plane (a particle's column, not all N^2 pairs)."""
    up = -gravity / torch.linalg.norm(gravity)
    flat = x - (x * up).sum(-1, keepdim=True) * up
    i, j = radius_pairs(flat, radius)  # self excluded: its ramp is 0
    d = x[j] - x[i]
    dz = (d * up).sum(-1)
    r2 = ((d * d).sum(-1) - dz * dz).clamp_min(0.0) / (radius * radius)
    w = torch.clamp(1.0 - r2, min=0.0) ** 2 * torch.clamp(dz / (0.5 * radius), 0.0, 1.0)
    return x.new_zeros(x.shape[0]).index_add_(0, i, w) / norm


def lattice_column(radius_spacings: float) -> float:
    """:func:`liquid_head`'s weight of one layer of a cubic lattice, columns of ``radius_spacings`` spacings, without
    the ramp: up to 2 spacings (the ramp is then 1 at one spacing above) a resting liquid reads its depth in layers;
    wider columns weigh the first layer above by the ramp (2/3 at 3 spacings)."""
    m = int(np.ceil(radius_spacings))
    g = np.arange(-m, m + 1)
    r2 = (np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2) ** 2).sum(-1) / radius_spacings**2
    return float(np.sum(np.clip(1.0 - r2, 0.0, None) ** 2))


def scatter_add_1d(src: torch.Tensor, index: torch.Tensor, size: int) -> torch.Tensor:
    return src.new_zeros(size).index_add_(0, index, src)


def lattice_density(r_liquid_spacings: float) -> float:
    """The kernel density of :func:`build_graph`'s ``density_rest`` feature at a site of a cubic lattice, for a
    radius of ``r_liquid_spacings`` lattice spacings (self included): the liquid at rest reads 0."""
    m = int(np.ceil(r_liquid_spacings))
    g = np.arange(-m, m + 1)
    r2 = (np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) ** 2).sum(-1) / r_liquid_spacings**2
    return float(np.sum(np.clip(1.0 - r2, 0.0, None) ** 3))


def batch_graphs(graphs: list[Graph]) -> Graph:
    """One disjoint graph from several: node sets concatenated, edge indices offset."""
    if len(graphs) == 1:
        return graphs[0]
    nodes = {k: torch.cat([g.nodes[k] for g in graphs]) for k in graphs[0].nodes}
    offsets = {k: np.cumsum([0] + [g.nodes[k].shape[0] for g in graphs[:-1]]).tolist() for k in nodes}
    edges = {}
    ends = graphs[0].ends
    for et, (rset, sset) in ends.items():
        rs, ss, fs = [], [], []
        for i, g in enumerate(graphs):
            r, s, f = g.edges[et]
            rs.append(r + offsets[rset][i])
            ss.append(s + offsets[sset][i])
            fs.append(f)
        edges[et] = (torch.cat(rs), torch.cat(ss), torch.cat(fs))
    sizes = {k: [n for g in graphs for n in g.sizes[k]] for k in nodes}
    return Graph(nodes, edges, sizes, dict(ends))
