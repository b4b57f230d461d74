"""Stable Neo-Hookean tets (kernels/elasticity.py) against float64 finite differences and analytic cases."""

import numpy as np
import pytest
import warp as wp

from softhand.kernels import elasticity

MU, LAM = elasticity.snh_lame(50e3, 0.45)  # soft tissue: 50 kPa, nu = 0.45


def tet_terms(x: np.ndarray, rest: np.ndarray, tets: np.ndarray, project: bool = False):
    """Energy (J), gradient (N,3) and assembled Hessian (3N,3N) of a tet mesh through the Warp kernel."""
    d = rest[tets[:, 1:]] - rest[tets[:, :1]]
    dm = np.transpose(d, (0, 2, 1))
    energy = wp.zeros(1, dtype=wp.float64, device="cpu")
    grad = wp.zeros(len(x), dtype=wp.vec3d, device="cpu")
    blocks = wp.zeros(len(tets) * elasticity.TET_HESSIAN_BLOCKS, dtype=wp.mat33d, device="cpu")
    x_in = wp.array(x, dtype=wp.vec3d, device="cpu")
    model = [
        wp.array(tets, dtype=wp.vec4i, device="cpu"),
        wp.array(np.linalg.inv(dm), dtype=wp.mat33d, device="cpu"),
        wp.array(np.linalg.det(dm) / 6.0, dtype=wp.float64, device="cpu"),
        MU,
        LAM,
        len(x),  # one world of every node
    ]
    active = wp.ones(1, dtype=int, device="cpu")  # the one world, its Hessian due
    wp.launch(elasticity.tet_energy, len(tets), [*model, x_in, active, energy], device="cpu")
    wp.launch(elasticity.tet_gradient_hessian, len(tets), [*model, x_in, int(project), active, active, grad, blocks], device="cpu")
    H = np.zeros((3 * len(x), 3 * len(x)))
    b = blocks.numpy().reshape(len(tets), 4, 4, 3, 3)
    for t, tet in enumerate(tets):
        for i in range(4):
            for j in range(4):
                H[3 * tet[i] : 3 * tet[i] + 3, 3 * tet[j] : 3 * tet[j] + 3] += b[t, i, j]
    return energy.numpy()[0], grad.numpy(), H


def two_tets():
    rest = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], dtype=np.float64) * 0.01
    tets = np.array([[0, 1, 2, 3], [1, 2, 3, 4]], dtype=np.int32)
    d = rest[tets[:, 1:]] - rest[tets[:, :1]]
    assert np.all(np.linalg.det(np.transpose(d, (0, 2, 1))) > 0), "positively oriented"
    return rest, tets


@pytest.mark.parametrize("case", ["stretched", "compressed", "near inversion", "inverted"])
def test_gradient_and_hessian_match_finite_differences(case):
    rest, tets = two_tets()
    rng = np.random.default_rng({"stretched": 0, "compressed": 1, "near inversion": 4, "inverted": 2}[case])
    x = rest + rng.normal(scale=0.002, size=rest.shape)
    if case == "compressed":
        x = rest * 0.8 + rng.normal(scale=0.001, size=rest.shape)
    if case == "near inversion":
        x = rest + rng.normal(scale=2e-4, size=rest.shape)
        x[3, 2] = 0.001  # the first tet's apex pressed to a tenth of its height: inside the barrier
    if case == "inverted":
        x[3, 2] = -0.004  # push the apex of the first tet through its base (below the barrier's floor)
    energy, grad, H = tet_terms(x, rest, tets)
    h = 1e-7
    dirs = np.eye(x.size)
    g_fd = np.array([(tet_terms(x + h * d.reshape(x.shape), rest, tets)[0] - tet_terms(x - h * d.reshape(x.shape), rest, tets)[0]) / (2 * h) for d in dirs])
    np.testing.assert_allclose(grad.ravel(), g_fd, atol=1e-8 * np.abs(g_fd).max())
    H_fd = np.stack([(tet_terms(x + h * d.reshape(x.shape), rest, tets)[1] - tet_terms(x - h * d.reshape(x.shape), rest, tets)[1]).ravel() / (2 * h) for d in dirs], axis=1)
    np.testing.assert_allclose(H, H_fd, atol=1e-7 * np.abs(H).max())
    np.testing.assert_allclose(H, H.T, atol=1e-10 * np.abs(H).max())


def test_projected_hessian_is_psd_and_exact_where_already_psd():
    rest, tets = two_tets()
    rng = np.random.default_rng(3)
    x = rest + rng.normal(scale=0.003, size=rest.shape)
    _, _, H = tet_terms(x, rest, tets)
    _, _, Hp = tet_terms(x, rest, tets, project=True)
    assert np.linalg.eigvalsh(H).min() < 0.0, "this configuration is indefinite"
    assert np.linalg.eigvalsh(Hp).min() > -1e-10 * np.abs(Hp).max()
    # Near rest every eigenvalue is already >= 0 (up to the 6 rigid modes), so projection changes nothing
    # beyond the round-off of the float32 decompositions the projected path uses (~1e-7 relative).
    x = rest + rng.normal(scale=1e-6, size=rest.shape)
    _, _, H = tet_terms(x, rest, tets)
    _, _, Hp = tet_terms(x, rest, tets, project=True)
    np.testing.assert_allclose(Hp, H, atol=1e-5 * np.abs(H).max())


def test_rest_is_stress_free_and_rigid_motion_costs_nothing():
    rest, tets = two_tets()
    e, g, _ = tet_terms(rest, rest, tets)
    assert abs(e) < 1e-15 and np.abs(g).max() < 1e-12
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    e, g, _ = tet_terms(rest @ R.T + 0.3, rest, tets)
    assert abs(e) < 1e-12 and np.abs(g).max() < 1e-9


def test_small_strain_matches_linear_elasticity():
    rest, tets = two_tets()
    E, nu = 50e3, 0.45
    eps = 1e-5 * np.array([[1.0, 0.3, 0.0], [0.3, -0.5, 0.2], [0.0, 0.2, 0.8]])
    energy, _, _ = tet_terms(rest + rest @ eps.T, rest, tets)
    mu = E / (2 * (1 + nu))
    lame = E * nu / ((1 + nu) * (1 - 2 * nu))
    d = rest[tets[:, 1:]] - rest[tets[:, :1]]
    volume = np.abs(np.linalg.det(d)).sum() / 6.0
    linear = volume * (mu * np.sum(eps * eps) + 0.5 * lame * np.trace(eps) ** 2)
    assert energy == pytest.approx(linear, rel=1e-4)


def test_inverted_tets_are_counted():
    rest, tets = two_tets()
    x = rest.copy()
    x[3, 2] = -0.004
    count = wp.zeros(1, dtype=int, device="cpu")
    inputs = [wp.array(tets, dtype=wp.vec4i, device="cpu"), len(x), wp.array(x, dtype=wp.vec3d, device="cpu"), count]  # one world
    wp.launch(elasticity.count_inverted, len(tets), inputs, device="cpu")
    assert count.numpy()[0] == 1


def test_inverted_element_is_pushed_back():
    rest, tets = two_tets()
    x = rest.copy()
    x[3, 2] = -0.004
    e, g, _ = tet_terms(x, rest, tets[:1])
    assert np.isfinite(e) and e > 0.0
    assert g[3, 2] < 0.0, "the energy decreases as the apex moves back up (+z): gradient along -z"


@wp.kernel
def _volume_terms(J: wp.array(dtype=wp.float64), lam: wp.float64, out: wp.array(dtype=wp.vec3d)):
    i = wp.tid()
    out[i] = elasticity.volume_terms(J[i], lam)


def volume_terms(J: np.ndarray) -> np.ndarray:
    """(len(J), 3): Phi, Phi' and Phi'' of the volume energy density at each J (Pa)."""
    out = wp.zeros(len(J), dtype=wp.vec3d, device="cpu")
    wp.launch(_volume_terms, len(J), [wp.array(J, dtype=wp.float64, device="cpu"), LAM, out], device="cpu")
    return out.numpy()


def test_volume_barrier_is_twice_differentiable_and_only_acts_near_inversion():
    """Above BARRIER_VOLUME the volume term is SNH's lam/2 (J - 1)^2 exactly; below, the barrier's value,
    slope and curvature join it and its floor's Taylor expansion without jumps (checked by central
    differences on both sides of each join), and the pressure resisting a tet's collapse is many times SNH's."""
    j_hat, j_floor = elasticity.BARRIER_VOLUME, elasticity.BARRIER_FLOOR
    above = np.linspace(j_hat, 1.5, 7)
    np.testing.assert_allclose(volume_terms(above)[:, 0], 0.5 * LAM * (above - 1.0) ** 2, rtol=1e-14)
    h = 1e-7
    for join in (j_hat, j_floor):
        for J in (join - 1e-5, join + 1e-5):
            f = volume_terms(np.array([J - h, J, J + h]))
            assert f[1, 1] == pytest.approx((f[2, 0] - f[0, 0]) / (2 * h), rel=1e-6, abs=1e-6 * LAM)
            assert f[1, 2] == pytest.approx((f[2, 1] - f[0, 1]) / (2 * h), rel=1e-5, abs=1e-5 * LAM)
        below, at = volume_terms(np.array([join - 1e-9, join + 1e-9]))
        np.testing.assert_allclose(below, at, rtol=1e-6, atol=1e-6 * LAM)
    assert volume_terms(np.array([j_floor]))[0, 1] < -10.0 * LAM  # SNH alone: lam (J - 1), about -lam
    assert np.all(np.diff(volume_terms(np.linspace(-0.5, j_hat, 50))[:, 0]) < 0.0), "the energy falls as J grows to the barrier"
