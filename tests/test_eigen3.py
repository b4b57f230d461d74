"""Closed-form symmetric 3x3 eigen-decomposition (kernels/eigen3.py) against numpy, degenerate cases too."""

import numpy as np
import warp as wp

from softhand.hand.kinematics import exp_so3
from softhand.kernels.eigen3 import symmetric_eigen3


@wp.kernel
def _decompose(A: wp.array(dtype=wp.mat33d), Q_out: wp.array(dtype=wp.mat33d), d_out: wp.array(dtype=wp.vec3d)):
    i = wp.tid()
    Q, d = symmetric_eigen3(A[i])
    Q_out[i] = Q
    d_out[i] = d


def test_eigen_decomposition_matches_numpy_including_repeated_eigenvalues():
    rng = np.random.default_rng(0)
    mats = []
    for _ in range(200):
        X = rng.normal(size=(3, 3))
        mats.append(X + X.T)
    for eig in ([2.0, 2.0, 5.0], [1.0, 1.0, 1.0], [0.0, 0.0, 3.0], [-1.0, 4.0, 4.0], [1e5, 1e5 + 1e-3, 7.0]):
        R = exp_so3(rng.normal(size=3))
        mats.append(R @ np.diag(eig) @ R.T)
    mats.append(np.zeros((3, 3)))
    mats.append(np.diag([3.0, -2.0, 1.0]))
    A = np.array(mats)
    Q = wp.zeros(len(A), dtype=wp.mat33d, device="cpu")
    d = wp.zeros(len(A), dtype=wp.vec3d, device="cpu")
    wp.launch(_decompose, len(A), [wp.array(A, dtype=wp.mat33d, device="cpu"), Q, d], device="cpu")
    Q, d = Q.numpy(), d.numpy()
    scale = np.abs(A).max(axis=(1, 2)) + 1e-300
    for k in range(len(A)):
        np.testing.assert_allclose(Q[k].T @ Q[k], np.eye(3), atol=1e-12)
        np.testing.assert_allclose(Q[k] @ np.diag(d[k]) @ Q[k].T, A[k], atol=1e-12 * scale[k])
        np.testing.assert_allclose(np.sort(d[k]), np.linalg.eigvalsh(A[k]), atol=1e-12 * scale[k])
