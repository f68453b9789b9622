import numpy as np
import pytest

import bvhlab


@pytest.fixture(scope="session")
def suzanne():
    return bvhlab.load_mesh(bvhlab.scene_path("suzanne"))


@pytest.fixture(scope="session")
def bunny():
    return bvhlab.load_mesh(bvhlab.scene_path("bunny"))


def quad_mesh():
    """Two triangles sharing the diagonal of the unit square in z = 0."""
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float32)
    return bvhlab.Mesh(v, np.array([[0, 1, 2], [0, 2, 3]]))
