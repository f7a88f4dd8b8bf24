"""fluidmanip: learned simulation of liquids manipulated by rigid bodies.

Units are SI throughout (metres, seconds, kilograms); the world frame is z-up with gravity
along -z. Poses follow the convention documented in :mod:`fluidmanip.geometry.pose`.

``import fluidmanip as fm`` gives the Python API of :mod:`fluidmanip.api`: ``fm.scene``, ``fm.GroundTruth``,
``fm.LearnedSimulator.from_checkpoint``, ``fm.simulate``, ``fm.load_episodes``, ``fm.chamfer``.
"""

__version__ = "0.1.0"

_API = ("scene", "GroundTruth", "LearnedSimulator", "simulate", "load_episodes", "chamfer", "Scene", "State", "Simulator")
__all__ = list(_API)


def __getattr__(name: str):
    # The entry points of fluidmanip.api, loaded on first use: `import fluidmanip` stays light for the CLI.
    if name in _API:
        from fluidmanip import api

        return getattr(api, name)
    raise AttributeError(f"module 'fluidmanip' has no attribute {name!r}")
