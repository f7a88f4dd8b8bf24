"""``fluidmanip view``: an interactive 3D viewer of episode and rollout files in the browser (viser).

- :mod:`fluidmanip.viewer.serve`: open the files, run the server (or take a screenshot);
- :mod:`fluidmanip.viewer.app`: the scene, the controls and playback;
- :mod:`fluidmanip.viewer.sides`: one drawn copy of an episode (truth or prediction);
- :mod:`fluidmanip.viewer.layout`: extents, side-by-side offset, camera;
- :mod:`fluidmanip.viewer.colors`: speed colouring;
- :mod:`fluidmanip.viewer.chamfer`: the per-frame Chamfer curve, computed in the background;
- :mod:`fluidmanip.viewer.browser`: headless Chromium screenshots and their particle pixels.
"""
