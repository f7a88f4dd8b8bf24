"""Hand-made cases for the learned-physics metrics."""

import numpy as np

from fluidmanip.evaluation.metrics import neighbour_density, poured_fraction
from fluidmanip.geometry import pose


def test_poured_fraction_counts_particles_outside_the_box_in_the_body_frame():
    verts = np.array([[-0.05, -0.05, 0.0], [0.05, 0.05, 0.1]])
    x = np.array([[0.0, 0.0, 0.05], [0.0, 0.0, 0.2], [0.2, 0.0, 0.05], [0.01, 0.01, 0.01]])
    poses = np.stack([pose.make_pose([0, 0, 0]), pose.make_pose([0.2, 0, 0])])
    f = poured_fraction(np.stack([x, x]), poses, verts)
    np.testing.assert_allclose(f, [0.5, 0.75])


def test_neighbour_density_of_a_lattice():
    s = 0.006
    g = np.arange(10) * s
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    inner = neighbour_density(x[None], 1.5 * s)[0]
    # 6 face + 12 edge neighbours inside for interior sites (sqrt(2) s < 1.5 s < sqrt(3) s), fewer at the boundary.
    assert 14.0 < inner < 18.0
    squeezed = neighbour_density(0.8 * x[None], 1.5 * s)[0]
    assert squeezed > inner + 4
