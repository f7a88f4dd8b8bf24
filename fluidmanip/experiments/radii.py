"""The radius study (the paper's appendix Figure 10): connectivity against the two radii.

For sampled frames of an episode file: the mean number of liquid neighbours per particle against
``r_l``, the mean number of particles with a liquid-object edge against ``r_ol``, and (for the
node-based baselines) the mean number of oversampled object vertices within ``r_ol`` of a particle.
Radii are in particle spacings.
"""

from __future__ import annotations

import numpy as np
import torch

from fluidmanip.data.episodes import EpisodeFile
from fluidmanip.geometry.oversample import oversample
from fluidmanip.geometry.query import BodyMesh, closest_points
from fluidmanip.geometry import pose
from fluidmanip.graph.neighbors import radius_pairs


def radius_study(path, r_l=np.linspace(1.0, 3.0, 9), r_ol=np.linspace(0.25, 4.0, 16), episodes: int = 3,
                 frames_per_episode: int = 5, oversample_factor: float = 3.0) -> dict:
    rng = np.random.default_rng(0)
    with EpisodeFile(path) as ef:
        spacing = float(ef.meta["spacing"])
        neigh = np.zeros(len(r_l))
        contact = np.zeros(len(r_ol))
        vertices = np.zeros(len(r_ol))
        count = 0
        for name in ef.names[:episodes]:
            ep = ef.load(name)
            solids = [k for k, o in enumerate(ep.objects) if not o.plane]
            bodies = {k: BodyMesh(*ep.mesh_of(k)) for k in solids}
            dense = {k: oversample(*ep.mesh_of(k), oversample_factor)[0] for k in solids}
            for t in rng.choice(len(ep.positions), size=min(frames_per_episode, len(ep.positions)), replace=False):
                x = ep.positions[t]
                xt = torch.as_tensor(x)
                for i, r in enumerate(r_l):
                    recv, _ = radius_pairs(xt, r * spacing)
                    neigh[i] += recv.numel() / len(x)
                dist = np.full((len(solids), len(x)), np.inf)
                for j, k in enumerate(solids):
                    dist[j] = np.abs(closest_points(bodies[k], ep.poses[t, k], x, max_dist=r_ol[-1] * spacing).signed_distance)
                verts = np.concatenate([pose.apply(ep.poses[t, k], dense[k]) for k in solids]) if solids else np.zeros((0, 3))
                for i, r in enumerate(r_ol):
                    contact[i] += float(np.sum(dist < r * spacing))
                    recv, _ = radius_pairs(xt, r * spacing, torch.as_tensor(verts))
                    vertices[i] += recv.numel() / len(x)
                count += 1
    return {"file": str(path), "spacing_m": spacing, "frames": count, "r_l_spacings": list(map(float, r_l)),
            "mean_liquid_neighbours": (neigh / count).tolist(), "r_ol_spacings": list(map(float, r_ol)),
            "particles_in_contact": (contact / count).tolist(), "vertices_per_particle_baselines": (vertices / count).tolist()}


def plot_radius_study(result: dict, path) -> None:
    from fluidmanip.viz.render import plot_curves

    plot_curves(str(path).replace(".png", "_rl.png"), {"neighbours": np.array(result["mean_liquid_neighbours"])},
                x=np.array(result["r_l_spacings"]), xlabel="r_l (particle spacings)", ylabel="mean liquid neighbours",
                title="liquid-liquid connectivity")
    plot_curves(str(path).replace(".png", "_rol.png"),
                {"particles with a liquid-object edge": np.array(result["particles_in_contact"]),
                 "baseline vertices per particle": np.array(result["vertices_per_particle_baselines"])},
                x=np.array(result["r_ol_spacings"]), xlabel="r_ol (particle spacings)", ylabel="count",
                title="liquid-object connectivity")
