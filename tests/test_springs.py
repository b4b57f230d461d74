"""Zero-length springs on nodes and rigid bodies (kernels/springs.py) against float64 finite differences.

Body rotations are perturbed as ``R = exp(d) R0``. The kernel's rotation gradient is the left-trivialised
one, so the gradient of ``f(d) = E(exp(d) R0)`` at ``d`` is ``J_l(d)^T g``; the Hessian of ``f`` at 0 is
compared with central differences of that gradient.
"""

import numpy as np
import warp as wp

from softhand.hand.kinematics import exp_so3, left_jacobian_so3
from softhand.kernels import springs

N_NODES, N_BODIES = 3, 2
# (kind A, index A, kind B, index B): every pairing the simulator uses.
SPRINGS = [
    (springs.NODE, 0, springs.FIXED, 0),  # node inertia / a pinned node
    (springs.BODY_POINT, 0, springs.FIXED, 0),  # body inertia (translation) or tracking
    (springs.BODY_VECTOR, 1, springs.FIXED, 0),  # body inertia (rotation) or orientation tracking
    (springs.BODY_POINT, 1, springs.NODE, 2),  # skin-bone coupling
    (springs.BODY_POINT, 0, springs.BODY_POINT, 1),  # joint anchor
    (springs.NODE, 1, springs.NODE, 2),
]


def make_case(seed: int):
    rng = np.random.default_rng(seed)
    n = len(SPRINGS)
    case = {
        "kind_a": np.array([s[0] for s in SPRINGS], dtype=np.int32),
        "index_a": np.array([s[1] for s in SPRINGS], dtype=np.int32),
        "kind_b": np.array([s[2] for s in SPRINGS], dtype=np.int32),
        "index_b": np.array([s[3] for s in SPRINGS], dtype=np.int32),
        "local_a": rng.normal(scale=0.02, size=(n, 3)),
        "local_b": rng.normal(scale=0.02, size=(n, 3)),
        "stiffness": rng.uniform(10.0, 100.0, size=n),
    }
    state = {
        "x": rng.normal(scale=0.03, size=(N_NODES, 3)),
        "com": rng.normal(scale=0.03, size=(N_BODIES, 3)),
        "rot": np.stack([exp_so3(rng.normal(size=3)) for _ in range(N_BODIES)]),
    }
    return case, state


def evaluate(case, state, project=False):
    dev = "cpu"
    n = len(case["stiffness"])
    arrays = [
        wp.array(case["kind_a"], dtype=int, device=dev),
        wp.array(case["index_a"], dtype=int, device=dev),
        wp.array(case["local_a"], dtype=wp.vec3d, device=dev),
        wp.array(case["kind_b"], dtype=int, device=dev),
        wp.array(case["index_b"], dtype=int, device=dev),
        wp.array(case["local_b"], dtype=wp.vec3d, device=dev),
        wp.array(case["stiffness"], dtype=wp.float64, device=dev),
        wp.array(state["x"], dtype=wp.vec3d, device=dev),
        wp.array(state["com"], dtype=wp.vec3d, device=dev),
        wp.array(state["rot"], dtype=wp.mat33d, device=dev),
    ]
    energy = wp.zeros(1, dtype=wp.float64, device=dev)
    worlds = [N_NODES, N_BODIES]  # one world of every node and body
    active = wp.ones(1, dtype=int, device=dev)
    wp.launch(springs.spring_energy, n, [*arrays[:7], *worlds, *arrays[7:], active, energy], device=dev)
    n_blocks = N_NODES + 2 * N_BODIES
    offsets, total = springs.hessian_offsets(case["kind_a"], case["kind_b"])
    offsets = wp.array(offsets, dtype=int, device=dev)
    grad = wp.zeros(n_blocks, dtype=wp.vec3d, device=dev)
    hess = wp.zeros(total, dtype=wp.mat33d, device=dev)
    wp.launch(springs.spring_gradient_hessian, n, [*arrays[:7], offsets, N_NODES, *worlds, *arrays[7:], int(project), active, grad, hess], device=dev)
    rows = wp.zeros(total, dtype=int, device=dev)
    cols = wp.zeros(total, dtype=int, device=dev)
    wp.launch(springs.spring_pattern, n, [arrays[0], arrays[1], arrays[3], arrays[4], offsets, N_NODES, rows, cols], device=dev)
    H = np.zeros((3 * n_blocks, 3 * n_blocks))
    for r, c, block in zip(rows.numpy(), cols.numpy(), hess.numpy()):
        H[3 * r : 3 * r + 3, 3 * c : 3 * c + 3] += block
    return energy.numpy()[0], grad.numpy().ravel(), H


def perturbed(state, delta):
    """State moved by ``delta``: nodes and centres of mass add, rotations go to exp(d) R."""
    d = delta.reshape(-1, 3)
    out = {"x": state["x"] + d[:N_NODES], "com": state["com"].copy(), "rot": state["rot"].copy()}
    for b in range(N_BODIES):
        out["com"][b] += d[N_NODES + 2 * b]
        out["rot"][b] = exp_so3(d[N_NODES + 2 * b + 1]) @ state["rot"][b]
    return out


def chart_gradient(case, state, delta):
    """Gradient of f(delta) = E(perturbed(state, delta)) from the kernel's left-trivialised gradient."""
    g = evaluate(case, perturbed(state, delta))[1].reshape(-1, 3)
    d = delta.reshape(-1, 3)
    for b in range(N_BODIES):
        r = N_NODES + 2 * b + 1
        g[r] = left_jacobian_so3(d[r]).T @ g[r]
    return g.ravel()


def test_spring_gradient_and_hessian_match_finite_differences():
    for seed in range(3):
        case, state = make_case(seed)
        energy, grad, H = evaluate(case, state)
        m = grad.size
        h = 1e-6
        g_fd = np.array(
            [(evaluate(case, perturbed(state, h * e))[0] - evaluate(case, perturbed(state, -h * e))[0]) / (2 * h) for e in np.eye(m)]
        )
        np.testing.assert_allclose(grad, g_fd, atol=1e-7 * np.abs(g_fd).max())
        H_fd = np.stack([(chart_gradient(case, state, h * e) - chart_gradient(case, state, -h * e)) / (2 * h) for e in np.eye(m)], axis=1)
        np.testing.assert_allclose(H, H_fd, atol=1e-6 * np.abs(H).max())


def test_projected_spring_hessian_is_psd_gauss_newton():
    case, state = make_case(4)
    _, _, H = evaluate(case, state)
    _, _, Hp = evaluate(case, state, project=True)
    assert np.linalg.eigvalsh(Hp).min() > -1e-9 * np.abs(Hp).max()
    # The projection drops only the lever's second-order term, which lives on rotation diagonal blocks.
    diff = np.abs(H - Hp).reshape(H.shape[0] // 3, 3, H.shape[1] // 3, 3).max(axis=(1, 3))
    rotation_blocks = [N_NODES + 2 * b + 1 for b in range(N_BODIES)]
    off = np.ones_like(diff, dtype=bool)
    off[rotation_blocks, rotation_blocks] = False
    assert diff[off].max() == 0.0


def test_energy_is_half_k_distance_squared():
    case, state = make_case(5)
    energy, _, _ = evaluate(case, state)
    expected = 0.0
    for s in range(len(SPRINGS)):
        p = []
        for side in ("a", "b"):
            kind, index, local = case[f"kind_{side}"][s], case[f"index_{side}"][s], case[f"local_{side}"][s]
            if kind == springs.NODE:
                p.append(state["x"][index])
            elif kind == springs.BODY_POINT:
                p.append(state["com"][index] + state["rot"][index] @ local)
            elif kind == springs.BODY_VECTOR:
                p.append(state["rot"][index] @ local)
            else:
                p.append(local)
        expected += 0.5 * case["stiffness"][s] * np.sum((p[0] - p[1]) ** 2)
    assert abs(energy - expected) < 1e-12 * expected
