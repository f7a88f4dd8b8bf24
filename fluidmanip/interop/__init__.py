"""Trajectories to and from other tools: exports (VTK, PLY, NPZ, LagrangeBench) and imports of
other solvers' per-frame particle files. :mod:`fluidmanip.interop.export` lists the formats."""
