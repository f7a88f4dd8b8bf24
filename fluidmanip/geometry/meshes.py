"""Procedural watertight rigid-body meshes: jugs, cups, containers, tools and the floor.

Conventions (all builders): metres, z up, body frame. Containers have their origin at the centre
of the bottom with the lowest point at z = 0; pouring spouts point to +x. Every result is a closed,
outward-wound solid (``is_volume``) whose walls are real slabs of the stated thickness.

Most vessels are solids of revolution built from a wall *centre line* in the (r, z) half-plane:
the outer and inner surfaces are its offsets by half the wall thickness along the normal, so a ray
cast inward from either surface crosses one wall thickness. Rims are flat caps perpendicular to
the wall with small chamfers, and the profile starts and ends on the axis, which makes the revolved
solid closed.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.interpolate import PchipInterpolator
from scipy.ndimage import gaussian_filter1d

# ---------------------------------------------------------------------------------------------
# profile helpers (2-D polylines of (r, z) points)


def _revolve(profile: np.ndarray, sections) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Revolve a closed (r, z) profile whose first and last points lie on the axis (r = 0).

    ``sections`` is a count (uniform angles) or an increasing array of angles in [0, 2 pi) (rad).
    Returns ``(vertices, faces, profile_index)`` with outward winding; ``profile_index`` gives the
    profile point each vertex came from.
    """
    p = np.asarray(profile, dtype=np.float64)
    if not (abs(p[0, 0]) < 1e-12 and abs(p[-1, 0]) < 1e-12 and np.all(p[1:-1, 0] > 0)):
        raise ValueError("profile must start and end on the axis (r = 0) and stay off it in between")
    n_ring = len(p) - 2
    th = np.asarray(sections, dtype=np.float64)
    if th.ndim == 0:
        th = 2 * np.pi * np.arange(int(sections)) / int(sections)
    sections = len(th)
    c, s = np.cos(th), np.sin(th)
    rings = np.stack([p[1:-1, 0, None] * c, p[1:-1, 0, None] * s, np.repeat(p[1:-1, 1, None], sections, 1)], -1)
    verts = np.concatenate([[[0, 0, p[0, 1]]], rings.reshape(-1, 3), [[0, 0, p[-1, 1]]]])
    idx = np.concatenate([[0], np.repeat(np.arange(1, n_ring + 1), sections), [len(p) - 1]])
    k = np.arange(sections)
    k1 = (k + 1) % sections
    ring = lambda j: 1 + j * sections  # noqa: E731
    faces = [np.stack([np.zeros(sections, int), ring(0) + k1, ring(0) + k], 1)]
    for j in range(n_ring - 1):
        a, b = ring(j) + k, ring(j) + k1
        c_, d = ring(j + 1) + k1, ring(j + 1) + k
        faces += [np.stack([a, b, c_], 1), np.stack([a, c_, d], 1)]
    last = len(verts) - 1
    faces.append(np.stack([np.full(sections, last), ring(n_ring - 1) + k, ring(n_ring - 1) + k1], 1))
    faces = np.concatenate(faces)
    if trimesh.Trimesh(verts, faces, process=False).volume < 0:
        faces = faces[:, ::-1]
    return verts, faces, idx


def _solid(verts: np.ndarray, faces: np.ndarray) -> trimesh.Trimesh:
    m = trimesh.Trimesh(verts, faces, process=True)
    if m.volume < 0:
        m.invert()
    return m


def _resample(pts: np.ndarray, step: float) -> np.ndarray:
    """Polyline resampled at (about) constant arc-length ``step``."""
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.concatenate([[0], np.cumsum(seg)])
    n = max(int(np.ceil(s[-1] / step)), 1)
    t = np.linspace(0, s[-1], n + 1)
    return np.stack([np.interp(t, s, pts[:, 0]), np.interp(t, s, pts[:, 1])], 1)


def _smooth_centerline(pts: np.ndarray, sigma: float, step: float = 5e-4) -> np.ndarray:
    """Round the corners of a centre line starting on the axis (Gaussian smoothing, arc length ``sigma``).

    The start is mirrored across the axis (so the line stays perpendicular to it) and the end is
    point-reflected (so a straight end stays straight and in place).
    """
    d = _resample(pts, step)
    m = int(4 * sigma / step) + 2
    m = min(m, len(d) - 1)
    head = d[1 : m + 1][::-1] * np.array([-1.0, 1.0])
    head[:, 1] = d[1 : m + 1][::-1, 1]
    tail = 2 * d[-1] - d[-m - 1 : -1][::-1]
    ext = np.concatenate([head, d, tail])
    sm = gaussian_filter1d(ext, sigma / step, axis=0, mode="nearest")[m : m + len(d)]
    sm[0, 0] = 0.0
    return sm


def _normals(pts: np.ndarray) -> np.ndarray:
    """Left normals (rotate the tangent by +90 degrees) of a dense polyline."""
    t = np.gradient(pts, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    return np.stack([-t[:, 1], t[:, 0]], 1)


def _decimate_idx(center: np.ndarray, max_angle_deg: float, max_len: float, keep=()) -> np.ndarray:
    """Indices of the points of a dense polyline needed for ``max_angle_deg`` turning / ``max_len`` spacing."""
    idx = [0]
    d = np.diff(center, axis=0)
    ang = np.arctan2(d[:, 1], d[:, 0])
    a0, length = ang[0], 0.0
    keep = set(int(k) for k in keep)
    for i in range(1, len(center) - 1):
        length += np.linalg.norm(d[i - 1])
        turn = abs((ang[i] - a0 + np.pi) % (2 * np.pi) - np.pi)
        if turn >= np.radians(max_angle_deg) or length >= max_len or i in keep:
            idx.append(i)
            a0, length = ang[i], 0.0
    idx.append(len(center) - 1)
    return np.array(idx)


def _refine(pts: np.ndarray, max_len: float) -> np.ndarray:
    """Insert points so that no segment of the polyline is longer than ``max_len``."""
    out = [pts[:1]]
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        n = max(int(np.ceil(np.linalg.norm(b - a) / max_len)), 1)
        out.append(a + (b - a) * (np.arange(1, n + 1)[:, None] / n))
    return np.concatenate(out)


def _straight_end(center: np.ndarray, length: float = 0.002) -> tuple[np.ndarray, int]:
    """Make the last ``length`` of a dense centre line straight (so the rim cap meets parallel walls
    at right angles); returns the new line and the index where the straight part starts."""
    s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(center, axis=0), axis=1))])
    k = int(np.searchsorted(s, s[-1] - length))
    t = center[k] - center[k - 1]
    t /= np.linalg.norm(t)
    c = center.copy()
    c[k:] = center[k] + (s[k:] - s[k])[:, None] * t
    return c, k


def _offsets(center: np.ndarray, half: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Outer (right) and inner (left) offsets of a dense centre line by ``half`` along its normals.

    A line that starts on the axis almost horizontally is taken as exactly perpendicular to it there
    (the revolved surface is smooth across the axis), so both offsets start on the axis."""
    n = _normals(center)
    if abs(center[0, 0]) < 1e-12 and abs(n[0, 0]) < 0.2:
        n[0] = [0.0, np.sign(n[0, 1])]
    half = np.broadcast_to(np.asarray(half, dtype=np.float64), (len(center),))
    outer = center - n * half[:, None]
    inner = center + n * half[:, None]
    for c in (outer, inner):  # a concave offset must not fold over itself
        if not np.all(np.sum(np.diff(c, axis=0) * np.diff(center, axis=0), axis=1) > 0):
            raise ValueError("wall too thick for the profile's curvature (its offset folds over); use a thinner wall")
    return outer, inner


def _clip_start(curve: np.ndarray, r_min: float) -> tuple[np.ndarray, int]:
    """Drop the start of ``curve`` where r < ``r_min``; returns ``(crossing point, first kept index)``."""
    i = int(np.argmax(curve[:, 0] >= r_min - 1e-12))
    if i == 0:
        return np.array([max(curve[0, 0], r_min), curve[0, 1]]), 1
    t = (r_min - curve[i - 1, 0]) / (curve[i, 0] - curve[i - 1, 0])
    return curve[i - 1] + t * (curve[i] - curve[i - 1]), i


def _wall(center: np.ndarray, half, angle: float = 15.0, max_len: float = 0.02, outer_rmin: float = 0.0, keep=()):
    """Outer surface, chamfered rim and inner surface of a wall around a dense centre line.

    ``center`` runs from the axis end (bottom) to the rim; ``half`` is the half-thickness (scalar
    or per point). The outer surface starts where it reaches r = ``outer_rmin`` (0: on the axis, or
    a stem radius) and the inner surface is clipped at the axis. Both are sampled at the same centre
    line points, so facing facets stay parallel; the last ``2 * half`` of the wall is straight and
    closed by a flat cap with 45-degree chamfers, which lies ``half / 2`` beyond the centre line's
    end (every rim edge is obtuse, so no ray from the surface leaves through a sliver). Returns
    ``(points, inner_weight)``: the open profile from the outer start to the inner end, and per point
    0 for outer, 1 for inner (blended over the rim). ``keep``: centre line indices to sample.
    """
    half = np.broadcast_to(np.asarray(half, dtype=np.float64), (len(center),)).copy()
    center, k = _straight_end(center, max(0.002, 2 * half[-1]))
    outer, inner = _offsets(center, half)
    idx = _decimate_idx(center, angle, max_len, keep=[k, *keep])
    o0, io = _clip_start(outer, outer_rmin)
    i0, ii = _clip_start(inner, 0.0)
    outer_pts = np.concatenate([[o0], outer[idx[idx >= io]]])
    inner_pts = np.concatenate([[i0], inner[idx[idx >= ii]]])[::-1]
    c, h = center[-1], half[-1]
    tang = (center[-1] - center[k]) / np.linalg.norm(center[-1] - center[k])
    out = np.array([tang[1], -tang[0]])
    # flat rim cap with 45-degree chamfers (h/2) on both edges: all rim edges are obtuse
    rim_pts = c + np.array([[0.5 * h, 0.5 * h], [-0.5 * h, 0.5 * h]]) @ np.stack([out, tang])
    pts = np.concatenate([outer_pts, rim_pts, inner_pts])
    w = np.concatenate([np.zeros(len(outer_pts)), [0.25, 0.75], np.ones(len(inner_pts))])
    return pts, w


def _vessel_half(center: np.ndarray, wall: float, bottom: float) -> np.ndarray:
    """Half-thickness blending from ``bottom / 2`` (horizontal centre line) to ``wall / 2`` (vertical)."""
    t = np.gradient(center, axis=0)
    sin2 = t[:, 1] ** 2 / np.sum(t**2, axis=1)
    return 0.5 * (bottom * (1 - sin2) + wall * sin2)


def _vessel(center: np.ndarray, wall: float, bottom: float, sections: int, **kw) -> trimesh.Trimesh:
    """Solid of revolution of a vessel wall whose dense centre line starts on the axis."""
    prof, _ = _wall(center, _vessel_half(center, wall, bottom), **kw)
    return _solid(*_revolve(prof, sections)[:2])


# ---------------------------------------------------------------------------------------------
# jugs


def vase(height=0.12, radius=0.045, wall=0.004, bottom=0.005, sections=32) -> trimesh.Trimesh:
    """Vase-like jug (the training jug): flat base, bulging belly, waist and flared lip.

    Metres, body frame: axis z, origin at the centre of the bottom, lowest point z = 0.
    ``radius`` is the largest outer radius (the belly), ``wall``/``bottom`` the thicknesses.
    Holds about 250 mL below half its height.
    """
    rc = radius - wall / 2
    zs = height * np.array([0.0, 0.35, 0.55, 0.82, 1.0])
    rs = rc * np.array([0.84, 1.0, 0.97, 0.70, 0.80])
    f = PchipInterpolator(zs, rs)
    z = np.linspace(bottom / 2, height - wall / 4, 200)
    center = np.concatenate([[[0.0, bottom / 2], [float(f(bottom / 2)), bottom / 2]], np.stack([f(z), z], 1)[1:]])
    return _vessel(_smooth_centerline(center, sigma=0.004), wall, bottom, sections)


def beaker(
    height=0.12,
    radius=0.045,
    wall=0.004,
    bottom=0.005,
    spout_length=0.01,
    spout_height=0.03,
    spout_half_angle=40.0,
    sections=32,
) -> trimesh.Trimesh:
    """Lab-beaker jug: straight cylinder with a pouring lip pulled out toward +x at the rim.

    Metres, body frame: axis z, origin at the centre of the bottom, lowest point z = 0, spout on
    +x. ``radius`` is the outer radius of the cylinder; the lip reaches ``spout_length`` further out
    at the rim and blends into the wall over the top ``spout_height`` and ``spout_half_angle``
    degrees either side of +x. The lip's wall keeps its thickness (measured perpendicular).
    """
    rc, h = radius - wall / 2, wall / 2
    z0 = height - spout_height
    top = wall + h / 2  # straight (vertical) lip below the rim: the lip is displaced rigidly there
    center = _smooth_centerline(np.array([[0.0, bottom / 2], [rc, bottom / 2], [rc, height - h / 2]]), sigma=0.004)
    band = np.linspace(z0, height - top, max(int(np.ceil((spout_height - top) / 0.006)), 1) + 1)
    keep = [int(np.argmin(np.abs(center[:, 1] - zl) + (center[:, 0] < rc - 1e-6))) for zl in band]
    prof, w_prof = _wall(center, _vessel_half(center, wall, bottom), keep=keep)
    w_ang = np.radians(spout_half_angle)
    n_in = max(int(np.ceil(2 * w_ang / (2 * np.pi) * sections * 2)), 4)
    n_out = max(sections - n_in, 8)
    angles = np.concatenate(
        [np.linspace(-w_ang, w_ang, n_in + 1)[:-1], np.linspace(w_ang, 2 * np.pi - w_ang, n_out + 1)[:-1]]
    )
    v, f, idx = _revolve(prof, angles)
    w_inner = w_prof[idx]
    r = np.hypot(v[:, 0], v[:, 1])
    th = np.arctan2(v[:, 1], v[:, 0])
    u = np.clip((v[:, 2] - z0) / (spout_height - top), 0, 1)
    a = np.where(np.abs(th) < w_ang, np.cos(0.5 * np.pi * th / w_ang) ** 2, 0.0)
    # smoothstep in z: the lip leaves the wall tangentially and ends vertical at the rim cap
    sz = u * u * (3 - 2 * u)
    disp = spout_length * a * sz
    # slope of the displaced wall: thicken the lip so its perpendicular thickness stays `wall`
    dz = spout_length * a * 6 * u * (1 - u) / (spout_height - top)
    dth = np.where(np.abs(th) < w_ang, -spout_length * sz * np.sin(np.pi * th / w_ang) * 0.5 * np.pi / w_ang, 0.0)
    grad = np.hypot(dz, dth / np.maximum(r, 1e-9))
    extra = 1.5 * wall * (np.sqrt(1 + grad**2) - 1)  # 1.5: margin for the facetted surfaces
    newr = r + disp - w_inner * extra
    scale = np.where(r > 1e-12, newr / np.maximum(r, 1e-12), 1.0)
    v = v * np.stack([scale, scale, np.ones_like(scale)], 1)
    return _solid(v, f)


def wine_bottle(
    height=0.20,
    radius=0.05,
    body_height=0.08,
    shoulder_height=0.03,
    neck_inner_radius=0.0135,
    wall=0.004,
    bottom=0.005,
    sections=28,
) -> trimesh.Trimesh:
    """Wine-bottle jug: wide cylindrical body tapering sharply (shoulder) into a narrow neck.

    Metres, body frame: axis z, origin at the centre of the bottom, lowest point z = 0.
    ``radius`` is the body's outer radius, ``body_height`` where the shoulder starts,
    ``neck_inner_radius`` the neck's bore. The body holds about 500 mL below the shoulder.
    """
    rc = radius - wall / 2
    rn = neck_inner_radius + wall / 2
    center = np.array(
        [
            [0.0, bottom / 2],
            [rc, bottom / 2],
            [rc, body_height],
            [rn, body_height + shoulder_height],
            [rn, height - wall / 4],
        ]
    )
    return _vessel(_smooth_centerline(center, sigma=0.004), wall, bottom, sections)


# ---------------------------------------------------------------------------------------------
# cups (bowl on a solid stem on a foot disc)


def _stemmed(bowl: np.ndarray, stem_radius, foot_radius, foot, max_len, sections) -> trimesh.Trimesh:
    """Revolve foot + solid stem + bowl; ``bowl`` runs from the outer surface at the stem top over the
    rim to the inner surface's end on the axis."""
    zj = bowl[0, 1]
    base = np.array([[0.0, 0.0], [foot_radius, 0.0], [foot_radius, foot], [stem_radius, foot], [stem_radius, zj]])
    prof = np.concatenate([_refine(base, max_len), _refine(bowl, max_len)[1:]])
    return _solid(*_revolve(prof, sections)[:2])


def martini(
    rim_radius=0.07,
    depth=0.07,
    stem_length=0.05,
    stem_radius=0.005,
    foot_radius=0.04,
    foot=0.005,
    wall=0.004,
    sections=32,
) -> trimesh.Trimesh:
    """Martini cup (the training cup): conical bowl on a solid stem on a foot disc.

    Metres, body frame: axis z, origin at the centre of the foot's underside, lowest point z = 0.
    ``rim_radius`` is the bowl's outer radius at the rim, ``depth`` the inner depth of the cone from
    its apex to the rim top.
    """
    h = wall / 2
    alpha = np.arctan2(depth, rim_radius)
    for _ in range(50):
        ta, ca, sa = np.tan(alpha), np.cos(alpha), np.sin(alpha)
        re = rim_radius - h * sa  # wall centre radius at the rim: the outer wall ends at rim_radius
        # inner depth = rim top (centre end + h/2 (sin + cos), see _wall) - inner apex (h / cos)
        inner_depth = re * ta + 0.5 * h * (sa + ca) - h / ca
        alpha = alpha + 0.5 * (depth - inner_depth) / re  # ~Newton step (d depth / d alpha ~ 2 re)
    ta, ca, sa = np.tan(alpha), np.cos(alpha), np.sin(alpha)
    s_stem = (stem_radius - h * sa) / ca  # centre-line arc length where the outer surface meets the stem
    z_c0 = foot + stem_length - s_stem * sa + h * ca
    r = np.linspace(0, re, 400)
    bowl, _ = _wall(np.stack([r, z_c0 + r * ta], 1), h, 12.0, 0.016, outer_rmin=stem_radius)
    return _stemmed(bowl, stem_radius, foot_radius, foot, 0.016, sections)


def wine(
    rim_radius=0.045,
    widest_radius=0.055,
    depth=0.08,
    stem_length=0.05,
    stem_radius=0.005,
    foot_radius=0.04,
    foot=0.005,
    wall=0.004,
    sections=32,
) -> trimesh.Trimesh:
    """Wine cup: ellipsoidal bowl narrowing to the rim, on a solid stem on a foot disc.

    Metres, body frame: axis z, origin at the centre of the foot's underside, lowest point z = 0.
    ``widest_radius`` is the bowl's largest outer radius, ``rim_radius`` the wall centre radius at
    the rim, ``depth`` the bowl depth (bottom to rim along the wall centre).
    """
    a = widest_radius - wall / 2
    phi_rim = np.pi - np.arcsin(min(rim_radius / a, 1.0))
    b = depth / (1 - np.cos(phi_rim))
    phi = np.linspace(0, phi_rim, 600)
    bowl, _ = _wall(np.stack([a * np.sin(phi), -b * np.cos(phi)], 1), wall / 2, 12.0, 0.016, outer_rmin=stem_radius)
    bowl[:, 1] += foot + stem_length - bowl[0, 1]
    return _stemmed(bowl, stem_radius, foot_radius, foot, 0.016, sections)


# ---------------------------------------------------------------------------------------------
# containers


def pot(inner_radius=0.06, height=0.09, wall=0.005, bottom=0.005, sections=40) -> trimesh.Trimesh:
    """Large open pot: a straight-walled cylinder with a flat bottom.

    Metres, body frame: axis z, origin at the centre of the bottom, lowest point z = 0.
    Holds about 450 mL at 4 cm depth.
    """
    rc = inner_radius + wall / 2
    center = _smooth_centerline(np.array([[0.0, bottom / 2], [rc, bottom / 2], [rc, height - wall / 4]]), sigma=0.004)
    return _vessel(center, wall, bottom, sections)


def drum(inner_radius=0.07, inner_length=0.12, wall=0.005, fins=0, fin_height=0.015, fin_thickness=0.005, sections=48):
    """Closed hollow cylinder (cement-mixer drum), optionally with internal radial fins.

    Metres, body frame: the axis is z, origin at the centre of the bottom cap's outer face (the
    solid spans z in [0, inner_length + 2 wall]). ``fins`` plates of ``fin_height`` x
    ``fin_thickness`` run the full inner length along the inner wall.
    """
    ro, L = inner_radius + wall, inner_length + 2 * wall

    def cyl(r, z0, z1):
        prof = np.array([[0.0, z0], [r, z0], [r, z1], [0.0, z1]])
        return _solid(*_revolve(_refine(prof, 0.025), sections)[:2])

    cavity = cyl(inner_radius, wall, wall + inner_length)
    if fins:
        plates = []
        for k in range(fins):
            box = trimesh.creation.box([fin_height + 0.002, fin_thickness, inner_length + 0.002])
            box.apply_translation([inner_radius - fin_height / 2 + 0.001, 0, wall + inner_length / 2])
            box.apply_transform(trimesh.transformations.rotation_matrix(2 * np.pi * k / fins, [0, 0, 1]))
            plates.append(box)
        cavity = trimesh.boolean.difference([cavity] + plates, engine="manifold")
    return trimesh.boolean.difference([cyl(ro, 0.0, L), cavity], engine="manifold")


# ---------------------------------------------------------------------------------------------
# tools and floor


def _rod_profile(radius, length, cap_points=4, max_len=0.01):
    """(r, z) profile of a rod of ``length`` between hemispherical caps centred at z=0 and z=length."""
    a = np.linspace(-np.pi / 2, 0, cap_points + 1)
    lower = np.stack([radius * np.cos(a), radius * np.sin(a)], 1)
    upper = np.stack([radius * np.cos(-a[::-1]), length - radius * np.sin(a[::-1])], 1)
    prof = np.concatenate([lower[:-1], _refine(np.array([lower[-1], upper[0]]), max_len), upper[1:]])
    prof[0, 0] = prof[-1, 0] = 0.0
    return prof


def stick(radius=0.006, length=0.20, sections=24) -> trimesh.Trimesh:
    """Stirring stick: solid cylinder along z, flat ends.

    Metres, body frame: origin at the centre of the bottom tip, the stick spans z in [0, length].
    """
    prof = np.concatenate([[[0.0, 0.0]], _refine(np.array([[radius, 0.0], [radius, length]]), 0.01), [[0.0, length]]])
    return _solid(*_revolve(prof, sections)[:2])


def ladle(inner_radius=0.028, wall=0.004, handle_radius=0.005, handle_length=0.18, handle_angle=60.0, sections=32):
    """Ladle: hemispherical bowl opening toward +z and a round handle rising from the rim.

    Metres, body frame: origin at the bowl sphere's centre (the bowl below z = 0; a short band and
    a flat rim on top of the hemisphere reach z = ``wall``); the handle leaves the rim at -x and
    rises at ``handle_angle`` degrees from horizontal.
    """
    ro = inner_radius + wall
    a = np.linspace(-np.pi / 2, 0, 13)
    rc = inner_radius + wall / 2
    # hemisphere, then a short cylindrical band and a chamfered rim (every rim edge obtuse)
    center = np.concatenate([np.stack([rc * np.cos(a), rc * np.sin(a)], 1), [[rc, 0.75 * wall]]])
    center = _resample(center, 5e-4)
    prof, _ = _wall(center, wall / 2, 7.5, 0.02)
    bowl = _solid(*_revolve(prof, sections)[:2])
    rod = _solid(*_revolve(_rod_profile(handle_radius, handle_length), 16)[:2])
    ang = np.radians(handle_angle)
    rot = trimesh.transformations.rotation_matrix(-(np.pi / 2 - ang), [0, 1, 0])  # z axis -> (-cos, 0, sin)
    rot[:3, 3] = [-(inner_radius + ro) / 2, 0.0, 0.0]
    rod.apply_transform(rot)
    return trimesh.boolean.union([bowl, rod], engine="manifold")


def floor(size=1.5, thickness=0.02, divisions=16) -> trimesh.Trimesh:
    """Floor slab: a ``size`` x ``size`` x ``thickness`` box whose top face is z = 0, centred on x = y = 0.

    Metres. Top and bottom faces are ``divisions`` x ``divisions`` grids so the surface has vertices
    spread over it.
    """
    n = divisions + 1
    g = np.linspace(-size / 2, size / 2, n)
    X, Y = np.meshgrid(g, g, indexing="ij")
    top = np.stack([X.ravel(), Y.ravel(), np.zeros(n * n)], 1)
    bot = top - [0, 0, thickness]
    verts = np.concatenate([top, bot])
    vid = np.arange(n * n).reshape(n, n)
    faces = []
    for off, flip in ((0, False), (n * n, True)):
        a, b, c, d = vid[:-1, :-1] + off, vid[1:, :-1] + off, vid[1:, 1:] + off, vid[:-1, 1:] + off
        q = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
        faces.append(q[:, ::-1] if flip else q)
    ring = np.concatenate([vid[:-1, 0], vid[-1, :-1], vid[::-1, -1][:-1], vid[0, ::-1][:-1]])  # boundary loop
    r1 = np.roll(ring, -1)
    faces.append(np.stack([ring, r1 + n * n, r1], 1))
    faces.append(np.stack([ring, ring + n * n, r1 + n * n], 1))
    return _solid(verts, np.concatenate(faces))
