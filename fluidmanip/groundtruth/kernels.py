"""Warp kernels of the Position Based Fluids solver (Macklin & Mueller 2013).

Particles carry unit mass, so densities are number densities (particles per m^3) and the rest
volume of a particle is ``1 / rho0``. All positions are world frame unless a name ends in
``_b`` (body frame). Rigid bodies are watertight ``wp.Mesh`` objects in their own frame, or a
half-space ``z_b <= 0`` (the floor plane).
"""

from __future__ import annotations

import warp as wp

from fluidmanip.geometry.query import closest_signed, to_body


@wp.struct
class Kernel:
    """SPH constants for support radius ``h``."""

    h: float
    h2: float
    poly6: float  # 315 / (64 pi h^9)
    spiky: float  # -45 / (pi h^6), the gradient coefficient
    inv_rho0: float
    eps: float  # relaxation (constraint-force mixing)
    xsph: float
    rest_volume: float
    # wall density table: samples on d in [0, wall_dmax], linearly interpolated
    wall_n: int
    wall_dmax: float


@wp.struct
class Friction:
    """Wall friction of one substep (see :func:`wall_drag`)."""

    band: float  # contact distance from the surface (m)
    keep: float  # share of the tangential wall-relative velocity the viscous drag keeps, exp(-k dt)
    mu: float  # kinetic Coulomb coefficient of every particle in contact
    film_mu: float  # extra Coulomb coefficient of film particles
    film_n: int  # fewer neighbours than this within h make a particle film


@wp.func
def w_poly6(k: Kernel, r2: float):
    x = k.h2 - r2
    if x <= 0.0:
        return 0.0
    return k.poly6 * x * x * x


@wp.func
def grad_spiky(k: Kernel, r: wp.vec3, r2: float):
    """Gradient of the spiky kernel at offset ``r`` (points from the neighbour towards ``r``'s origin side times -1)."""
    if r2 >= k.h2 or r2 < 1.0e-18:
        return wp.vec3(0.0)
    rl = wp.sqrt(r2)
    x = k.h - rl
    return r * (k.spiky * x * x / rl)


@wp.func
def wall_lookup(table: wp.array(dtype=wp.vec2), k: Kernel, d: float):
    """(density, d density / d distance) of the wall at distance ``d`` (clamped to the table)."""
    if d >= k.wall_dmax:
        return wp.vec2(0.0, 0.0)
    t = wp.max(d, 0.0) / k.wall_dmax * float(k.wall_n - 1)
    i0 = wp.min(int(t), k.wall_n - 2)
    f = t - float(i0)
    return table[i0] * (1.0 - f) + table[i0 + 1] * f


@wp.kernel
def predict(
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    xp: wp.array(dtype=wp.vec3),
    g: wp.vec3,
    dt: float,
    vmax: float,
    clamped: wp.array(dtype=wp.int32),
):
    """Predict ``xp = x + v dt`` under gravity; the velocity is clamped to ``vmax`` here only, so the
    velocity derived from the positions afterwards is the one the positions moved with."""
    i = wp.tid()
    vi = v[i] + g * dt
    s = wp.length(vi)
    if s > vmax:
        vi = vi * (vmax / s)
        wp.atomic_add(clamped, 0, 1)
    xp[i] = x[i] + vi * dt


@wp.kernel
def build_neighbors(
    grid: wp.uint64,
    xp: wp.array(dtype=wp.vec3),
    h: float,
    max_nbrs: int,
    nbrs: wp.array(dtype=wp.int32),
    counts: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    xi = xp[i]
    h2 = h * h
    c = int(0)
    j = int(0)
    query = wp.hash_grid_query(grid, xi, h)
    while wp.hash_grid_query_next(query, j):
        if j != i and c < max_nbrs:
            d = xp[j] - xi
            if wp.dot(d, d) < h2:
                nbrs[i * max_nbrs + c] = j
                c += 1
    counts[i] = c


@wp.kernel
def wall_planes_mesh(
    mesh: wp.uint64,
    xf: wp.transform,
    xp: wp.array(dtype=wp.vec3),
    max_dist: float,
    body: int,
    n_particles: int,
    wall_n: wp.array(dtype=wp.vec3),
    wall_off: wp.array(dtype=float),
):
    """Tangent plane of the nearest surface of one body, ``d(x) = dot(n, x) + off`` (world)."""
    i = wp.tid()
    found, c, n, d, face, u, v = closest_signed(mesh, to_body(xf, xp[i]), max_dist)
    slot = body * n_particles + i
    if found:
        nw = wp.transform_vector(xf, n)
        wall_n[slot] = nw
        wall_off[slot] = -wp.dot(nw, wp.transform_point(xf, c))
    else:
        wall_n[slot] = wp.vec3(0.0)
        wall_off[slot] = 1.0e6


@wp.kernel
def wall_planes_plane(
    xf: wp.transform,
    body: int,
    n_particles: int,
    wall_n: wp.array(dtype=wp.vec3),
    wall_off: wp.array(dtype=float),
):
    i = wp.tid()
    nw = wp.transform_vector(xf, wp.vec3(0.0, 0.0, 1.0))
    slot = body * n_particles + i
    wall_n[slot] = nw
    wall_off[slot] = -wp.dot(nw, wp.transform_get_translation(xf))


@wp.func
def _kernel_shell(q: float):
    """``int_q^1 (1 - r^2)^3 r^2 dr``: the poly6 kernel's weight beyond ``q`` support radii along a ray."""
    qc = wp.clamp(q, 0.0, 1.0)
    q2 = qc * qc
    q3 = q2 * qc
    tail = q3 / 3.0 - 3.0 * q3 * q2 / 5.0 + 3.0 * q3 * q2 * q2 / 7.0 - q3 * q3 * q3 / 9.0
    return 16.0 / 315.0 - tail


@wp.kernel
def wall_coverage_mesh(
    mesh: wp.uint64,
    xf: wp.transform,
    xp: wp.array(dtype=wp.vec3),
    max_dist: float,
    h: float,
    rays: wp.array(dtype=wp.vec3),
    body: int,
    n_particles: int,
    wall_scale: wp.array(dtype=float),
):
    """The share of the tangent half-space's wall density that lies behind the body's surface, seen from each
    particle: rays (``rays``, unit, in a frame whose third axis is the outward normal) weighted by the
    kernel beyond where each meets the surface, over the same for the tangent plane. 1 at a flat wall
    whatever its thickness; below 1 at a convex edge (a rim, an orifice's lip), above 1 in a concave corner."""
    i = wp.tid()
    slot = body * n_particles + i
    xb = to_body(xf, xp[i])
    found, c, n, d, face, u, v = closest_signed(mesh, xb, max_dist)
    scale = float(1.0)
    if found and d > 1.0e-3 * h:
        a = wp.vec3(1.0, 0.0, 0.0)
        if wp.abs(n[0]) > 0.7:
            a = wp.vec3(0.0, 1.0, 0.0)
        t1 = wp.normalize(wp.cross(n, a))
        t2 = wp.cross(n, t1)
        seen = float(0.0)
        ref = float(0.0)
        for k in range(rays.shape[0]):
            r = rays[k]
            dirb = t1 * r[0] + t2 * r[1] + n * r[2]
            q = wp.mesh_query_ray(mesh, xb, dirb, h)
            if q.result:
                seen += _kernel_shell(q.t / h)
            if r[2] < -1.0e-6:
                ref += _kernel_shell(d / (-r[2] * h))
        if ref > 1.0e-12:
            scale = seen / ref
    wall_scale[slot] = scale


@wp.kernel
def compute_lambda(
    xp: wp.array(dtype=wp.vec3),
    nbrs: wp.array(dtype=wp.int32),
    counts: wp.array(dtype=wp.int32),
    max_nbrs: int,
    k: Kernel,
    n_bodies: int,
    n_particles: int,
    wall_n: wp.array(dtype=wp.vec3),
    wall_off: wp.array(dtype=float),
    wall_table: wp.array(dtype=wp.vec2),
    wall_scale: wp.array(dtype=float),
    lam: wp.array(dtype=float),
    density: wp.array(dtype=float),
):
    i = wp.tid()
    xi = xp[i]
    rho = k.poly6 * k.h2 * k.h2 * k.h2
    grad_i = wp.vec3(0.0)
    sum2 = float(0.0)
    for m in range(counts[i]):
        j = nbrs[i * max_nbrs + m]
        r = xi - xp[j]
        r2 = wp.dot(r, r)
        rho += w_poly6(k, r2)
        gj = grad_spiky(k, r, r2) * k.inv_rho0
        grad_i += gj
        sum2 += wp.dot(gj, gj)
    for b in range(n_bodies):
        slot = b * n_particles + i
        n = wall_n[slot]
        w = wall_lookup(wall_table, k, wp.dot(n, xi) + wall_off[slot]) * wall_scale[slot]
        rho += w[0]
        grad_i += n * (w[1] * k.inv_rho0)
    c = rho * k.inv_rho0 - 1.0
    li = float(0.0)
    if c > 0.0:
        li = -c / (wp.dot(grad_i, grad_i) + sum2 + k.eps)
    lam[i] = li
    density[i] = rho * k.inv_rho0


@wp.kernel
def apply_delta(
    xp: wp.array(dtype=wp.vec3),
    nbrs: wp.array(dtype=wp.int32),
    counts: wp.array(dtype=wp.int32),
    max_nbrs: int,
    k: Kernel,
    lam: wp.array(dtype=float),
    n_bodies: int,
    n_particles: int,
    wall_n: wp.array(dtype=wp.vec3),
    wall_off: wp.array(dtype=float),
    wall_table: wp.array(dtype=wp.vec2),
    wall_scale: wp.array(dtype=float),
    xp_out: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    xi = xp[i]
    li = lam[i]
    dp = wp.vec3(0.0)
    for m in range(counts[i]):
        j = nbrs[i * max_nbrs + m]
        r = xi - xp[j]
        dp += grad_spiky(k, r, wp.dot(r, r)) * (li + lam[j])
    for b in range(n_bodies):
        slot = b * n_particles + i
        n = wall_n[slot]
        w = wall_lookup(wall_table, k, wp.dot(n, xi) + wall_off[slot]) * wall_scale[slot]
        dp += n * (w[1] * li)
    xp_out[i] = xi + dp * k.inv_rho0


@wp.func
def wall_drag(p0: wp.vec3, p1: wp.vec3, n: wp.vec3, keep: float, mu: float, dn: float):
    """Friction on the tangential body-relative displacement ``p1 - p0`` of a particle in contact.

    Coulomb (kinetic coefficient ``mu``): the displacement shrinks by ``mu`` times the normal
    correction ``dn`` the contact made in this substep (at most to zero), i.e. the particle
    decelerates by ``mu`` times its normal acceleration; then viscous drag keeps ``keep = exp(-k dt)``
    of what is left, so the tangential velocity decays as ``exp(-k t)``. Both laws are per unit
    time, not per substep.
    """
    d = p1 - p0
    tang = d - n * wp.dot(d, n)
    tl = wp.length(tang)
    if tl < 1.0e-12:
        return p1
    left = wp.max(tl - mu * dn, 0.0) * keep
    return p1 - tang * (1.0 - left / tl)


@wp.func
def apply_friction(p0: wp.vec3, p1: wp.vec3, n: wp.vec3, f: Friction, count: int, dn: float):
    """:func:`wall_drag` with the particle's Coulomb coefficient: ``f.mu``, plus ``f.film_mu`` when it has
    fewer than ``f.film_n`` neighbours within h (a film or a drop at a contact line, not the bulk)."""
    mu = f.mu
    if count < f.film_n:
        mu = mu + f.film_mu
    if f.keep < 1.0 or mu > 0.0:
        return wall_drag(p0, p1, n, f.keep, mu, dn)
    return p1


@wp.kernel
def collide_mesh(
    mesh: wp.uint64,
    xf_prev: wp.transform,
    xf_cur: wp.transform,
    x: wp.array(dtype=wp.vec3),
    xp: wp.array(dtype=wp.vec3),
    rs: float,
    max_dist: float,
    f: Friction,
    counts: wp.array(dtype=wp.int32),
    ccd: int,
):
    """Keep particles ``rs`` outside a moving watertight mesh; friction on those within ``f.band`` of it.

    The continuous check casts a ray along the particle's path relative to the body, from its
    start position in the previous body frame to its predicted position in the current one;
    a front-face hit means it crossed the surface, and it is stopped at the hit point. Particles
    in contact (projected, or closer than ``f.band`` to the surface) lose tangential motion relative
    to the body by :func:`apply_friction`; ``counts`` are their neighbour counts.
    """
    i = wp.tid()
    p0 = to_body(xf_prev, x[i])
    p1 = to_body(xf_cur, xp[i])
    p_in = p1
    hit = bool(False)
    contact = bool(False)
    n = wp.vec3(0.0)
    if ccd != 0:
        dvec = p1 - p0
        length = wp.length(dvec)
        if length > 1.0e-9:
            dirn = dvec / length
            ray = wp.mesh_query_ray(mesh, p0, dirn, length)
            if ray.result and ray.sign > 0.0:
                n = ray.normal
                p1 = p0 + dirn * ray.t + n * rs
                hit = True
    # A few passes settle particles in concave corners, where leaving one face can enter the other's margin.
    for it in range(3):
        found, c, nn, d, face, u, v = closest_signed(mesh, p1, max_dist)
        if it == 0 and found and d < f.band:
            contact = True
            n = nn
        if not found or d >= rs * 0.999:
            break
        p1 = c + nn * rs
        n = nn
        hit = True
    if hit or contact:
        p1 = apply_friction(p0, p1, n, f, counts[i], wp.max(wp.dot(p1 - p_in, n), 0.0))
        xp[i] = wp.transform_point(xf_cur, p1)


@wp.kernel
def collide_plane(
    xf_prev: wp.transform,
    xf_cur: wp.transform,
    x: wp.array(dtype=wp.vec3),
    xp: wp.array(dtype=wp.vec3),
    rs: float,
    f: Friction,
    counts: wp.array(dtype=wp.int32),
):
    """Keep particles ``rs`` above the plane ``z_b = 0`` of a (possibly moving) half-space; friction on those within ``f.band``."""
    i = wp.tid()
    p1 = to_body(xf_cur, xp[i])
    if p1[2] < f.band:
        p0 = to_body(xf_prev, x[i])
        dn = wp.max(rs - p1[2], 0.0)
        p1 = wp.vec3(p1[0], p1[1], wp.max(p1[2], rs))
        p1 = apply_friction(p0, p1, wp.vec3(0.0, 0.0, 1.0), f, counts[i], dn)
        xp[i] = wp.transform_point(xf_cur, p1)


@wp.kernel
def update_velocity(
    x: wp.array(dtype=wp.vec3),
    xp: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    inv_dt: float,
):
    i = wp.tid()
    v[i] = (xp[i] - x[i]) * inv_dt
    x[i] = xp[i]


@wp.kernel
def xsph_viscosity(
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    nbrs: wp.array(dtype=wp.int32),
    counts: wp.array(dtype=wp.int32),
    max_nbrs: int,
    k: Kernel,
    v_out: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    xi = x[i]
    vi = v[i]
    acc = wp.vec3(0.0)
    for m in range(counts[i]):
        j = nbrs[i * max_nbrs + m]
        r = xi - x[j]
        acc += (v[j] - vi) * w_poly6(k, wp.dot(r, r))
    v_out[i] = vi + acc * (k.xsph * k.rest_volume)
