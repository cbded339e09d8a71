"""face_base (the "face-base" orientation every trajectory may use), checked against its definition with
numpy's own cross products: object +z towards the base origin, object x as near base x as can be (base y
where z is nearly along base x), a right-handed orthonormal frame, for any batch shape."""
import numpy as np
import pytest

from emulator.trajectory import face_base


def _by_definition(p: np.ndarray) -> np.ndarray:
    z = -p / np.linalg.norm(p)
    ref = np.array([0.0, 1.0, 0.0]) if abs(z[0]) > 0.999 else np.array([1.0, 0.0, 0.0])
    x = ref - np.dot(ref, z) * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


@pytest.mark.parametrize("shape", [(1, 3), (5, 3), (300, 3), (4, 6, 3), (3,)])
def test_face_base_is_the_frame_its_definition_gives(shape):
    rng = np.random.default_rng(2)
    p = rng.normal(size=shape) * 2.0
    flat = p.reshape(-1, 3)
    flat[::4] = [5.0, 1e-4, -2e-4]          # z nearly along base -x: base y takes over
    flat[1::7] = [-3.0, 0.0, 0.0]           # exactly along base x
    p = flat.reshape(shape)
    rot = face_base(p)
    assert rot.shape == shape[:-1] + (3, 3)
    for r, q in zip(rot.reshape(-1, 3, 3), flat):
        assert np.allclose(r, _by_definition(q), atol=1e-12)
        assert np.allclose(r.T @ r, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(r), 1.0)


def test_face_base_of_no_points_is_empty():
    assert face_base(np.zeros((0, 3))).shape == (0, 3, 3)
