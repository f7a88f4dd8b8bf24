"""LagrangeBench / DeepMind-GNS dataset layout: particle trajectories with wall particles.

Layout (one folder per dataset; each split is one export, ``--split train|valid|test``)::

    OUT/metadata.json
    OUT/<split>.h5    /<00000>/position       [T, N + M, 3] float32, world frame, m
                      /<00000>/particle_type  [N + M] int32
                      /<00001>/...            trajectories numbered from 00000 in export order
                                              (attrs source_file, source_episode name the origin)

Particles ``0..N-1`` are the liquid (type 0, ``FLUID``), then the objects' boundary particles
object by object (:mod:`fluidmanip.interop.boundary`, ``spacing`` apart on each surface; a floor
only under the region the liquid reaches): type 1 (``SOLID_WALL``) for stationary objects, 2
(``MOVING_WALL``) for kinematic ones: LagrangeBench's ``NodeType`` values, both of which its
loader treats as kinematic, i.e. given, not predicted.

``metadata.json`` holds the keys LagrangeBench's ``H5Dataset`` and case set-up read (``dim``,
``dt``, ``write_every``, ``dx``, ``bounds`` ``[[lo, hi]] * 3``, ``periodic_boundary_conditions``,
``default_connectivity_radius``, ``num_particles_max``, ``sequence_length_<split>``,
``num_trajs_<split>``; a length counts frames, as LagrangeBench's own files do) and the keys
DeepMind's ``learning_to_simulate`` reads (``sequence_length``, in steps: frames - 1; ``bounds``, ``default_connectivity_radius``, ``dim``, ``dt``); both read the normalisation
statistics ``vel_mean``, ``vel_std``, ``acc_mean``, ``acc_std`` ``[3]``: per-axis mean and standard
deviation over all liquid particles and frames of the per-frame displacement ``x_t - x_(t-1)``
(m per frame) and of the second difference ``x_(t+1) - 2 x_t + x_(t-1)`` (m per frame^2), the
unscaled differences both codes normalise. The statistics come from the first split exported
into ``OUT`` (``stats_split`` says which; export ``train`` first); later splits extend ``bounds``
and ``num_particles_max`` and add their own lengths. DeepMind's TFRecord container itself is not
written: its loader reads the same arrays from its own file type.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from fluidmanip import __version__
from fluidmanip.atomic import atomic_file
from fluidmanip.errors import FluidmanipError
from fluidmanip.geometry.pose import apply, apply_inverse
from fluidmanip.interop.boundary import sample_mesh, sample_plane

FLUID, SOLID_WALL, MOVING_WALL = 0, 1, 2
SPLITS = ("train", "valid", "test")
# Connectivity radius in lattice spacings: the learned simulator's default liquid radius r_l.
RADIUS_SPACINGS = 1.8


class _Moments:
    """Per-axis running sums for a mean and a (population) standard deviation, in float64."""

    def __init__(self):
        self.n, self.s, self.ss = 0, np.zeros(3), np.zeros(3)

    def add(self, x: np.ndarray) -> None:
        x = np.asarray(x, np.float64).reshape(-1, 3)
        self.n += len(x)
        self.s += x.sum(0)
        self.ss += (x * x).sum(0)

    def result(self) -> tuple[list[float], list[float]]:
        mean = self.s / max(self.n, 1)
        var = np.maximum(self.ss / max(self.n, 1) - mean**2, 0.0)
        return mean.tolist(), np.sqrt(var).tolist()


def _fluid_box(readers: list, frames: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for r, fr in zip(readers, frames):
        for t in fr:
            x = r[t]
            lo, hi = np.minimum(lo, x.min(0)), np.maximum(hi, x.max(0))
    return lo, hi


def _boundary_points(ep, box: tuple[np.ndarray, np.ndarray], spacing: float, cache: dict) -> list[tuple[int, np.ndarray]]:
    """``(object index, body-frame samples [M_k, 3])`` for every object of ``ep``."""
    out = []
    for k, o in enumerate(ep.objects):
        v, f = ep.mesh_of(k)
        if o.plane:
            corners = np.array([[box[i][0], box[j][1], box[l][2]] for i in (0, 1) for j in (0, 1) for l in (0, 1)])
            body = apply_inverse(ep.poses[0, k], corners)
            lo = np.maximum(body.min(0), np.asarray(v).min(0))
            hi = np.minimum(body.max(0), np.asarray(v).max(0))
            key = (o.mesh, "plane", tuple(np.round(lo[:2], 9)), tuple(np.round(hi[:2], 9)))
            if key not in cache:
                cache[key] = sample_plane(lo, hi, spacing)
        else:
            key = (o.mesh, "surface")
            if key not in cache:
                cache[key] = sample_mesh(v, f, spacing, seed=0)
        out.append((k, cache[key]))
    return out


def _read_metadata(path: Path) -> dict | None:
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise FluidmanipError(f"{path} is not readable JSON ({exc}); remove it or choose another --out") from None


def _check_compatible(old: dict, new: dict, path: Path) -> None:
    for key in ("dim", "dt", "dx", "default_connectivity_radius"):
        if key in old and not np.isclose(float(old[key]), float(new[key]), rtol=1e-9, atol=0.0):
            raise FluidmanipError(f"{path} was written for {key} = {old[key]}, this export has {new[key]}; "
                                  "use another --out for a dataset with other settings")


def export_split(tf, names: list[str], frames_of, out: Path, split: str = "train", radius: float | None = None,
                 predicted: bool = False) -> list[Path]:
    """Write ``OUT/<split>.h5`` from episodes ``names`` of the open :class:`TrajectoryFile` ``tf`` and
    create or extend ``OUT/metadata.json``; returns the two paths."""
    if split not in SPLITS:
        raise FluidmanipError(f"--split must be one of {', '.join(SPLITS)}, got {split!r}")
    spacing, dt = tf.spacing, tf.dt
    radius = float(radius) if radius is not None else RADIUS_SPACINGS * spacing
    if radius <= 0:
        raise FluidmanipError(f"--radius must be positive, got {radius}")
    eps = [tf.episode(n) for n in names]
    readers = [ep.reader(predicted=predicted) for ep in eps]
    frames = [frames_of(ep) for ep in eps]
    lengths = sorted({len(fr) for fr in frames})
    if len(lengths) > 1:
        raise FluidmanipError(f"LagrangeBench needs trajectories of one length; these have {lengths} frames: "
                              f"pass --frames {lengths[0]}")
    if lengths[0] < 3:
        raise FluidmanipError(f"trajectories of {lengths[0]} frame(s) have no accelerations; export at least 3 frames")
    meta_path = out / "metadata.json"
    old = _read_metadata(meta_path)
    if old is not None:  # before anything is written
        _check_compatible(old, {"dim": 3, "dt": dt, "dx": spacing, "default_connectivity_radius": radius}, meta_path)
    lo, hi = _fluid_box(readers, frames)
    floor_box = (lo - 2 * radius, hi + 2 * radius)
    cache: dict = {}
    vel, acc = _Moments(), _Moments()
    box_lo, box_hi = np.full(3, np.inf), np.full(3, -np.inf)
    counts = []
    h5_path = out / f"{split}.h5"
    with atomic_file(h5_path, ".h5") as tmp, h5py.File(tmp, "w") as f:
        for i, (ep, reader, fr) in enumerate(zip(eps, readers, frames)):
            bodies = _boundary_points(ep, floor_box, spacing, cache)
            kinds = [np.full(len(p), MOVING_WALL if ep.objects[k].kinematic else SOLID_WALL, np.int32) for k, p in bodies]
            types = np.concatenate([np.full(reader.particles, FLUID, np.int32)] + kinds)
            g = f.create_group(f"{i:05d}")
            g.attrs["source_file"] = tf.path.name
            g.attrs["source_episode"] = ep.name
            g.create_dataset("particle_type", data=types)
            pos = g.create_dataset("position", shape=(len(fr), len(types), 3), dtype=np.float32, chunks=(1, len(types), 3))
            history: list[np.ndarray] = []
            for j, t in enumerate(fr):
                x = reader[t].astype(np.float64)
                walls = [apply(ep.poses[t, k], p) for k, p in bodies]
                frame = np.concatenate([x] + walls).astype(np.float32)
                pos[j] = frame
                box_lo, box_hi = np.minimum(box_lo, frame.min(0)), np.maximum(box_hi, frame.max(0))
                # Statistics from the stored float32 positions, the values a loader will difference.
                xs = frame[: reader.particles].astype(np.float64)
                if history:
                    vel.add(xs - history[-1])
                if len(history) >= 2:
                    acc.add(xs - 2 * history[-1] + history[-2])
                history = (history + [xs])[-2:]
            counts.append(len(types))
    box_lo, box_hi = box_lo - radius, box_hi + radius
    seq = lengths[0]
    new = {
        "case": f"fluidmanip {tf.meta.get('scene', '')}".strip(),
        "solver": "fluidmanip learned rollout" if predicted else "fluidmanip PBF (Warp)",
        "description": "Liquid manipulated by rigid bodies; walls as boundary particles (types 1 stationary, 2 moving).",
        "dim": 3,
        "dx": spacing,
        "dt": dt,
        "write_every": 1,
        "t_end": (seq - 1) * dt,
        "periodic_boundary_conditions": [False, False, False],
        "default_connectivity_radius": radius,
        "particle_types": {str(FLUID): "fluid", str(SOLID_WALL): "stationary wall", str(MOVING_WALL): "moving wall"},
        "boundary_spacing": spacing,
        "fluidmanip_version": __version__,
    }
    if old is not None:
        meta = {**old}
        lo_old = np.array([b[0] for b in old["bounds"]])
        hi_old = np.array([b[1] for b in old["bounds"]])
        box_lo, box_hi = np.minimum(box_lo, lo_old), np.maximum(box_hi, hi_old)
        meta["num_particles_max"] = max(int(old.get("num_particles_max", 0)), max(counts))
    else:
        meta = dict(new)
        meta["num_particles_max"] = max(counts)
        (meta["vel_mean"], meta["vel_std"]), (meta["acc_mean"], meta["acc_std"]) = vel.result(), acc.result()
        meta["stats_split"] = split
        meta["stats_samples"] = {"velocity": vel.n, "acceleration": acc.n}
    meta["bounds"] = [[float(a), float(b)] for a, b in zip(box_lo, box_hi)]
    meta[f"sequence_length_{split}"] = seq
    meta[f"num_trajs_{split}"] = len(eps)
    meta.setdefault("sources", {})[split] = tf.path.name
    # DeepMind's loader knows one sequence length, in steps (a trajectory holds one more frame):
    # the training split's, else the first split's.
    if split == "train" or "sequence_length" not in meta:
        meta["sequence_length"] = seq - 1
    with atomic_file(meta_path, ".json") as tmp:
        tmp.write_text(json.dumps(meta, indent=1))
    return [h5_path, meta_path]
