"""fluidmanip: learned simulation of liquids manipulated by rigid bodies.

Units are SI throughout (metres, seconds, kilograms); the world frame is z-up with gravity
along -z. Poses follow the convention documented in :mod:`fluidmanip.geometry.pose`.
"""

__version__ = "0.1.0"
