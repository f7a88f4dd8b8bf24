"""The few entry points a script or notebook needs, re-exported as ``import fluidmanip as fm``.

* :func:`scene` -- a catalog family or a scene YAML file, as one episode at frame 0 (settled);
* :class:`GroundTruth` -- the Position Based Fluids solver with the settings a scene runs with;
* :class:`LearnedSimulator` -- a trained network (``LearnedSimulator.from_checkpoint(path)``);
* :func:`simulate` -- any simulator on a scene, positions ``[T, N, 3]`` as numpy;
* :func:`load_episodes` -- the episodes of a generated or rollout HDF5 file;
* :func:`chamfer` -- the symmetric Chamfer distance between two point sets (m), the paper's metric.

Both simulators satisfy :class:`fluidmanip.state.Simulator` and start from the same frame 0 for the
same scene. Arrays are numpy at this boundary; the learned simulator keeps torch tensors inside.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from fluidmanip.evaluation.metrics import chamfer
from fluidmanip.groundtruth.params import PBFParams
from fluidmanip.groundtruth.settling import FRICTION_KEY, VISCOSITY_KEY, run_params, settle
from fluidmanip.scenes.families import REFERENCE_SPACING
from fluidmanip.scenes.scene import Scene
from fluidmanip.simulator import LearnedSimulator
from fluidmanip.state import Simulator, State, simulate_frames

__all__ = ["scene", "GroundTruth", "LearnedSimulator", "simulate", "load_episodes", "chamfer", "Scene", "State", "Simulator"]


def scene(family_or_yaml: str | Path, seed: int = 0, episode: int = 0, frames: int | None = None,
          spacing: float = REFERENCE_SPACING, settle_liquid: bool = True, params: PBFParams | None = None,
          device: str = "cpu") -> Scene:
    """Episode ``episode`` of a catalog family (``"rotation"``, ``"stirring"``, ...; ``fluidmanip families``
    lists them) or of a scene YAML file, as ``fluidmanip generate --seed seed`` would make it.

    Args:
        family_or_yaml: a family name, or the path of a ``.yaml`` / ``.yml`` scene file.
        seed, episode: the episode's random draw (the same pair gives the same scene).
        frames: cut the motion to this many frames (default: the scene's own length).
        spacing: liquid lattice spacing (m).
        settle_liquid: run the shared settling step (:func:`fluidmanip.groundtruth.settling.settle`), so the scene
            is at frame 0 for every simulator; False keeps the seeded liquid and its ``settle_frames``.
        params: ground-truth settings to settle with (default :class:`PBFParams` at ``spacing``).
        device: Warp device for settling.
    """
    from fluidmanip.data.generate import episode_config, scene_source
    from fluidmanip.scenes.scene_config import build_scene

    params = params or PBFParams(spacing=spacing)
    cfg = episode_config(scene_source(str(family_or_yaml)), int(seed), int(episode), params.spacing, frames)
    built = build_scene(cfg, params.spacing, params.rest_separation)
    info = dict(built.info)
    if cfg.viscosity is not None:
        info[VISCOSITY_KEY] = float(cfg.viscosity)
    if cfg.wall_friction is not None:
        info[FRICTION_KEY] = float(cfg.wall_friction)
    built = dataclasses.replace(built, info=info)
    return settle(built, params, device) if settle_liquid else built


class GroundTruth:
    """The ground-truth simulator (:class:`fluidmanip.groundtruth.solver.PBFSolver`) behind the contract, with the
    settings each scene runs with (:func:`fluidmanip.groundtruth.settling.run_params`: substeps for its particle
    count, its own viscosity and wall friction), as generated episodes do.

    ``init(scene) -> State`` and ``step(state, controls) -> State``; states hold numpy arrays.
    """

    def __init__(self, params: PBFParams | None = None, device: str = "cpu"):
        self.params = params or PBFParams()
        self.device = device
        self.solver = None  # the solver of the scene of the last init()

    def init(self, scene: Scene) -> State:
        from fluidmanip.groundtruth.solver import PBFSolver

        self.solver = PBFSolver(run_params(scene, self.params), self.device)
        return self.solver.init(scene)

    def step(self, state: State, controls) -> State:
        if self.solver is None:
            raise RuntimeError("call init(scene) before step()")
        return self.solver.step(state, controls)


def simulate(sim: Simulator, scene: Scene, frames: int | None = None, progress: bool = False) -> np.ndarray:
    """Positions ``[T, N, 3]`` float32 (world frame, m) of ``scene`` under ``sim``, frame 0 included."""
    return simulate_frames(sim, scene, frames, progress)


def load_episodes(path: str | Path) -> list:
    """Every complete episode of a file that ``fluidmanip generate`` wrote, as :class:`fluidmanip.data.episodes.Episode`
    (numpy arrays: ``positions`` ``[T, N, 3]`` world m, ``poses`` ``[T, Q, 7]``, the meshes and attributes)."""
    from fluidmanip.data.episodes import EpisodeFile

    with EpisodeFile(path) as ef:
        return [ef.load(name) for name in ef.names]
