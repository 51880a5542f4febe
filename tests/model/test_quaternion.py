"""model.quaternion on its own: the rotation algebra every pose, perturbation and export relies on."""

import numpy as np
import pytest

from armpose_gpu.model import quaternion as quat

RNG = np.random.default_rng(7)


def random_quats(n: int) -> np.ndarray:
    return quat.normalize(RNG.normal(size=(n, 4)))


def test_normalize_gives_unit_length_and_leaves_zero_alone():
    q = quat.normalize(RNG.normal(size=(50, 4)) * 3.0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-12)
    assert np.all(np.isfinite(quat.normalize(np.zeros(4))))


def test_canonical_has_non_negative_w_and_the_same_rotation():
    q = random_quats(100)
    c = quat.canonical(q)
    assert np.all(c[:, 0] >= 0)
    np.testing.assert_allclose(quat.to_matrix(c), quat.to_matrix(q), atol=1e-12)


def test_to_matrix_is_a_rotation():
    m = quat.to_matrix(random_quats(100))
    np.testing.assert_allclose(m @ np.swapaxes(m, -1, -2), np.broadcast_to(np.eye(3), m.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=1e-12)


def test_multiply_composes_like_matrices_and_applies_b_first():
    a, b = random_quats(40), random_quats(40)
    np.testing.assert_allclose(quat.to_matrix(quat.multiply(a, b)), quat.to_matrix(a) @ quat.to_matrix(b), atol=1e-12)
    v = RNG.normal(size=(40, 3))
    np.testing.assert_allclose(quat.rotate(quat.multiply(a, b), v), quat.rotate(a, quat.rotate(b, v)), atol=1e-12)


def test_identity_and_conjugate_inverse():
    q = random_quats(30)
    identity = np.array([1.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(quat.multiply(q, identity), q, atol=1e-15)
    np.testing.assert_allclose(
        quat.canonical(quat.multiply(q, quat.conjugate(q))), np.broadcast_to(identity, q.shape), atol=1e-12
    )


def test_rotate_matches_the_matrix():
    q = random_quats(60)
    v = RNG.normal(size=(60, 3))
    np.testing.assert_allclose(quat.rotate(q, v), np.einsum("nij,nj->ni", quat.to_matrix(q), v), atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 0.3, np.pi / 2, np.pi])
def test_from_axis_angle_turns_by_that_angle_about_that_axis(angle):
    axis = np.array([0.0, 0.0, 2.0])  # not unit: normalised
    q = quat.from_axis_angle(axis, angle)
    np.testing.assert_allclose(
        quat.rotate(q, np.array([1.0, 0.0, 0.0])), [np.cos(angle), np.sin(angle), 0.0], atol=1e-12
    )
    np.testing.assert_allclose(quat.rotate(q, axis), axis, atol=1e-12)


def test_from_two_vectors_takes_a_to_b_also_when_opposite():
    a = RNG.normal(size=(50, 3))
    b = RNG.normal(size=(50, 3))
    b[:5] = -a[:5]  # half turns
    b[5:8] = a[5:8] * 2.0  # no turn
    q = quat.from_two_vectors(a, b)
    unit = lambda x: x / np.linalg.norm(x, axis=-1, keepdims=True)  # noqa: E731
    np.testing.assert_allclose(quat.rotate(q, unit(a)), unit(b), atol=1e-9)
    np.testing.assert_allclose(quat.canonical(q[5:8]), np.broadcast_to([1.0, 0, 0, 0], (3, 4)), atol=1e-12)


def test_from_matrix_inverts_to_matrix():
    q = quat.canonical(random_quats(200))
    q[:3] = quat.from_axis_angle(np.eye(3), np.full(3, np.pi))  # half turns: Shepperd's other branches
    back = quat.from_matrix(quat.to_matrix(q))
    np.testing.assert_allclose(np.abs(np.sum(back * q, axis=-1)), 1.0, atol=1e-9)  # q or -q (w = 0 for half turns)
    np.testing.assert_allclose(back[3:], q[3:], atol=1e-9)
