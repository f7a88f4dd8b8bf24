"""Frame 0 of a scene, shared by every simulator: the solver settings a scene runs with, and settling.

A scene from the catalog carries the liquid as seeded, with ``settle_frames > 0``: the ground truth
brings it to rest before frame 0 (:meth:`PBFSolver.init`). :func:`settle` does that once and returns
the scene at frame 0 (settled positions and velocities, ``settle_frames = 0``), so the ground truth, the
learned simulator and the trivial predictors all start from the same liquid. Settling a settled scene
returns it unchanged.

The ground truth's run on the settled scene is bit-identical to its run on the seeded one: its state
at frame 0 is the same positions and velocities either way.
"""

from __future__ import annotations

import dataclasses

from fluidmanip.groundtruth.params import PBFParams
from fluidmanip.scenes.scene import Scene

VISCOSITY_KEY = "viscosity"  # scene.info key: the scene's XSPH viscosity, where its config sets one
FRICTION_KEY = "wall_friction"  # scene.info key: the scene's wall drag rate (1/s), where its config sets one


def run_params(scene: Scene, params: PBFParams | None = None) -> PBFParams:
    """The solver settings ``scene`` runs with: ``params`` (default :class:`PBFParams`) for its particle
    count (:meth:`PBFParams.for_particle_count`), with the scene's own viscosity and wall friction where its
    ``info`` records them (as :func:`fluidmanip.api.scene` does), the same rule generated episodes follow."""
    run = (params or PBFParams()).for_particle_count(len(scene.particles))
    if scene.info.get(VISCOSITY_KEY) is not None:
        run = dataclasses.replace(run, xsph=float(scene.info[VISCOSITY_KEY]))
    if scene.info.get(FRICTION_KEY) is not None:
        run = dataclasses.replace(run, friction=float(scene.info[FRICTION_KEY]))
    return run


def settle(scene: Scene, params: PBFParams | None = None, device: str = "cpu", solver=None) -> Scene:
    """``scene`` at frame 0: the ground truth's settled liquid (positions and velocities) and ``settle_frames = 0``.

    ``params`` are the solver settings as given to the ground truth (:func:`run_params` is applied here);
    ``solver``, a :class:`PBFSolver`, settles with exactly its settings instead (a caller that runs the
    scene on that solver afterwards).
    """
    if scene.settle_frames <= 0:
        return scene
    if solver is None:
        from fluidmanip.groundtruth.solver import PBFSolver  # Warp loads only when a scene needs settling

        solver = PBFSolver(run_params(scene, params), device)
    state = solver.init(scene)
    return dataclasses.replace(scene, particles=state.positions.copy(), velocities=state.velocities.copy(), settle_frames=0)
