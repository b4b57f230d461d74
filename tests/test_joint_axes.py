"""Dot-product joint-axis and limit energies (kernels/joint_axes.py) against float64 finite differences."""

import numpy as np
import pytest
import warp as wp

from softhand.hand.kinematics import axis_angle_matrix, exp_so3, left_jacobian_so3
from softhand.kernels import joint_axes

N_NODES = 2  # rotation unknowns sit after the node blocks, as in the simulator


def evaluate(terms, rot, project=False):
    dev = "cpu"
    n = len(terms["stiffness"])
    args = [
        wp.array(terms["body_a"], dtype=int, device=dev),
        wp.array(terms["axis_a"], dtype=wp.vec3d, device=dev),
        wp.array(terms["body_b"], dtype=int, device=dev),
        wp.array(terms["axis_b"], dtype=wp.vec3d, device=dev),
        wp.array(terms["target"], dtype=wp.float64, device=dev),
        wp.array(terms["stiffness"], dtype=wp.float64, device=dev),
        wp.array(terms["one_sided"], dtype=int, device=dev),
        wp.array(rot, dtype=wp.mat33d, device=dev),
    ]
    energy = wp.zeros(1, dtype=wp.float64, device=dev)
    world_bodies = len(rot)  # one world of every body
    active = wp.ones(1, dtype=int, device=dev)
    wp.launch(joint_axes.axis_energy, n, [*args[:-1], world_bodies, args[-1], active, energy], device=dev)
    n_blocks = N_NODES + 2 * len(rot)
    grad = wp.zeros(n_blocks, dtype=wp.vec3d, device=dev)
    hess = wp.zeros(4 * n, dtype=wp.mat33d, device=dev)
    wp.launch(joint_axes.axis_gradient_hessian, n, [*args[:-1], N_NODES, world_bodies, args[-1], int(project), active, grad, hess], device=dev)
    H = np.zeros((3 * len(rot), 3 * len(rot)))
    blocks = hess.numpy().reshape(n, 2, 2, 3, 3)
    for t in range(n):
        bodies = (terms["body_a"][t], terms["body_b"][t])
        for i in range(2):
            for j in range(2):
                H[3 * bodies[i] : 3 * bodies[i] + 3, 3 * bodies[j] : 3 * bodies[j] + 3] += blocks[t, i, j]
    g = grad.numpy()[N_NODES + 1 :: 2].ravel()  # the rotation blocks only
    return energy.numpy()[0], g, H


def make_terms(seed):
    rng = np.random.default_rng(seed)
    unit = lambda v: v / np.linalg.norm(v, axis=-1, keepdims=True)  # noqa: E731
    n = 6
    return {
        "body_a": np.array([0, 0, 1, 1, 0, 2], dtype=np.int32),
        "body_b": np.array([1, 2, 2, 0, 1, 1], dtype=np.int32),
        "axis_a": unit(rng.normal(size=(n, 3))),
        "axis_b": unit(rng.normal(size=(n, 3))),
        "target": rng.uniform(-0.5, 0.5, size=n),
        "stiffness": rng.uniform(0.1, 2.0, size=n),
        "one_sided": np.array([0, 0, 1, 1, 0, 1], dtype=np.int32),
    }, np.stack([exp_so3(rng.normal(size=3)) for _ in range(3)])


def chart_gradient(terms, rot, delta):
    d = delta.reshape(-1, 3)
    moved = np.stack([exp_so3(d[b]) @ rot[b] for b in range(len(rot))])
    g = evaluate(terms, moved)[1].reshape(-1, 3)
    return np.concatenate([left_jacobian_so3(d[b]).T @ g[b] for b in range(len(rot))])


@pytest.mark.parametrize("seed", range(3))
def test_axis_terms_match_finite_differences(seed):
    terms, rot = make_terms(seed)
    _, grad, H = evaluate(terms, rot)
    h = 1e-6
    m = 3 * len(rot)

    def energy_at(delta):
        d = delta.reshape(-1, 3)
        return evaluate(terms, np.stack([exp_so3(d[b]) @ rot[b] for b in range(len(rot))]))[0]

    g_fd = np.array([(energy_at(h * e) - energy_at(-h * e)) / (2 * h) for e in np.eye(m)])
    np.testing.assert_allclose(grad, g_fd, atol=1e-7 * np.abs(g_fd).max())
    H_fd = np.stack([(chart_gradient(terms, rot, h * e) - chart_gradient(terms, rot, -h * e)) / (2 * h) for e in np.eye(m)], axis=1)
    np.testing.assert_allclose(H, H_fd, atol=1e-6 * np.abs(H).max())
    _, _, Hp = evaluate(terms, rot, project=True)
    assert np.linalg.eigvalsh(Hp).min() > -1e-12


def test_limit_as_dot_product_is_sine_of_the_excess():
    """A child axis b turned by q about the hinge n, against the parent axis R(n, lo) (n x b): sin(q - lo)."""
    n = np.array([0.0, 0.0, 1.0])
    b = np.array([1.0, 0.0, 0.0])
    lo = np.radians(-15.0)
    parent_axis = axis_angle_matrix(n, lo) @ np.cross(n, b)
    for q in np.radians([-40.0, -15.0, 0.0, 60.0]):
        terms = {
            "body_a": np.array([0], dtype=np.int32),
            "body_b": np.array([1], dtype=np.int32),
            "axis_a": parent_axis[None],
            "axis_b": b[None],
            "target": np.zeros(1),
            "stiffness": np.array([2.0]),
            "one_sided": np.array([1], dtype=np.int32),
        }
        energy, _, _ = evaluate(terms, np.stack([np.eye(3), axis_angle_matrix(n, q)]))
        expected = 0.5 * 2.0 * min(np.sin(q - lo), 0.0) ** 2
        assert energy == pytest.approx(expected, abs=1e-15)
