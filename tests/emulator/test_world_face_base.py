"""face_base (the "face-base" orientation every trajectory may use), checked against its definition with
numpy's own cross products: object +z towards the base origin, object x as near base x as can be (base y
where z is nearly along base x), a right-handed orthonormal frame, for any batch shape; and to the bit
against the same formulas written with numpy's broadcasting over rows of three (the form every world's
crossings were computed with: the component-by-component form may not change one)."""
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


def _broadcast_form(p: np.ndarray) -> np.ndarray:
    z = -p / np.sqrt(np.einsum("...i,...i->...", p, p))[..., None]
    zx = z[..., 0]
    near = np.abs(zx) > 0.999
    x = -zx[..., None] * z
    x[..., 0] += 1.0
    if near.any():
        x[near] = np.array([0.0, 1.0, 0.0]) - z[near, 1:2] * z[near]
    x /= np.sqrt(np.einsum("...i,...i->...", x, x))[..., None]
    y = np.stack([z[..., 1] * x[..., 2] - z[..., 2] * x[..., 1], z[..., 2] * x[..., 0] - z[..., 0] * x[..., 2],
                  z[..., 0] * x[..., 1] - z[..., 1] * x[..., 0]], -1)
    return np.stack([x, y, z], -1)


@pytest.mark.parametrize("shape", [(1, 3), (2, 3), (5, 3), (384, 3), (768, 3), (4, 6, 3), (128, 3, 3), (3,), (0, 3)])
def test_face_base_is_the_broadcast_form_to_the_bit(shape):
    rng = np.random.default_rng(6)
    for trial in range(20):
        p = rng.normal(size=shape) * rng.lognormal(sigma=2.0)
        flat = p.reshape(-1, 3)
        if trial % 2 and len(flat):
            flat[::4] = [5.0, 1e-4, -2e-4]      # near base x: base y takes over
            flat[1::7] = [-3.0, 0.0, 0.0]
            flat[2::9] = [0.0, 0.0, -1e-300]    # tiny: the sums of squares underflow
        p = flat.reshape(shape)
        with np.errstate(all="ignore"):   # the underflowed points' frames are NaN in both forms
            assert face_base(p).tobytes() == _broadcast_form(p).tobytes()
    strided = rng.normal(size=(50, 6))[:, ::2]   # not contiguous
    assert face_base(strided).tobytes() == _broadcast_form(strided).tobytes()
