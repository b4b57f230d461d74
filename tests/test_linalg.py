"""The block CG and the BSR refill (kernels/linalg.py) against dense numpy references."""

import numpy as np
import pytest
import warp as wp
import warp.sparse as wsp

from kernels import linalg

DEV = "cpu"


def block_spd_system(n_blocks: int, seed: int = 0):
    """A sparse, well-conditioned SPD matrix of 3x3 blocks (a chain plus random links) and its pattern."""
    rng = np.random.default_rng(seed)
    pairs = {(i, i + 1) for i in range(n_blocks - 1)} | {tuple(sorted(rng.choice(n_blocks, 2, replace=False))) for _ in range(n_blocks)}
    dense = np.zeros((3 * n_blocks, 3 * n_blocks))
    for i, j in pairs:
        J = rng.normal(size=(3, 6))
        local = J.T @ J  # an "element" coupling blocks i and j, PSD
        idx = np.r_[3 * i : 3 * i + 3, 3 * j : 3 * j + 3]
        dense[np.ix_(idx, idx)] += local
    dense += 0.5 * np.eye(3 * n_blocks)
    rows, cols = np.nonzero(np.abs(dense.reshape(n_blocks, 3, n_blocks, 3)).sum(axis=(1, 3)))
    blocks = dense.reshape(n_blocks, 3, n_blocks, 3).transpose(0, 2, 1, 3)[rows, cols]
    return dense, rows.astype(np.int32), cols.astype(np.int32), blocks


def bsr(n_blocks, rows, cols, blocks):
    A = wsp.bsr_zeros(n_blocks, n_blocks, wp.mat33d, device=DEV)
    wsp.bsr_set_from_triplets(
        A, wp.array(rows, dtype=int, device=DEV), wp.array(cols, dtype=int, device=DEV), wp.array(blocks, dtype=wp.mat33d, device=DEV)
    )
    A.nnz_sync()
    return A


def block_cg(A, diag_index, rhs: np.ndarray, tol: float, max_iter: int):
    """Run the kernels as the solver does: x with A x = rhs, and the iteration count."""
    n = len(rhs)
    vec = lambda: wp.zeros(n, dtype=wp.vec3d, device=DEV)  # noqa: E731
    x, r, z, p, Ap = vec(), vec(), vec(), vec(), vec()
    precond = wp.zeros(n, dtype=wp.mat33d, device=DEV)
    cg = np.zeros(linalg.N_CG_SCALARS)
    cg[linalg.TOL2] = tol**2
    cg = wp.array(cg, dtype=wp.float64, device=DEV)
    cg_int = np.zeros(linalg.N_CG_INTS, dtype=np.int32)
    cg_int[linalg.CG_MAX] = max_iter
    cg_int = wp.array(cg_int, dtype=int, device=DEV)
    grad = wp.array(-rhs, dtype=wp.vec3d, device=DEV)
    wp.launch(linalg.invert_blocks, n, [A.values, diag_index, precond], device=DEV)
    wp.launch(linalg.cg_begin, n, [grad, precond, cg, x, r, z, p], device=DEV)
    wp.launch(linalg.cg_start, 1, [cg, cg_int], device=DEV)

    def iteration():
        linalg.launch_matvec_dot(A, p, Ap, cg, DEV)
        wp.launch(linalg.cg_update, n, [p, Ap, precond, cg, x, r, z], device=DEV)
        wp.launch(linalg.cg_direction, n, [z, cg, p], device=DEV)
        wp.launch(linalg.cg_finish_iteration, 1, [cg, cg_int], device=DEV)

    wp.capture_while(cg_int[linalg.CG_CONTINUE : linalg.CG_CONTINUE + 1], iteration)
    return x.numpy(), int(cg_int.numpy()[linalg.CG_ITER])


def reference_pcg(dense: np.ndarray, rhs: np.ndarray, iterations: int) -> np.ndarray:
    """Textbook block-Jacobi PCG from zero (Saad, Iterative Methods, Alg. 9.1), a fixed number of steps."""
    n = len(dense) // 3
    inv = [np.linalg.inv(dense[3 * i : 3 * i + 3, 3 * i : 3 * i + 3]) for i in range(n)]
    precond = lambda v: np.concatenate([inv[i] @ v[3 * i : 3 * i + 3] for i in range(n)])  # noqa: E731
    x = np.zeros_like(rhs)
    r = rhs.copy()
    z = precond(r)
    p = z.copy()
    for _ in range(iterations):
        Ap = dense @ p
        alpha = (r @ z) / (p @ Ap)
        x, r_new = x + alpha * p, r - alpha * Ap
        z_new = precond(r_new)
        p = z_new + (r_new @ z_new) / (r @ z) * p
        r, z = r_new, z_new
    return x


@pytest.fixture(scope="module")
def system():
    dense, rows, cols, blocks = block_spd_system(40)
    A = bsr(40, rows, cols, blocks)
    nnz = A.nnz
    _, _, diag = linalg.refill_plan(rows, cols, A.offsets.numpy()[:41], A.columns.numpy()[:nnz])
    return dense, A, wp.array(diag, dtype=int, device=DEV)


def test_cg_solves_an_spd_block_system(system):
    dense, A, diag = system
    rhs = np.random.default_rng(1).normal(size=len(dense))
    x, iterations = block_cg(A, diag, rhs.reshape(-1, 3), tol=1e-10, max_iter=500)
    np.testing.assert_allclose(x.ravel(), np.linalg.solve(dense, rhs), rtol=0, atol=1e-8 * np.abs(np.linalg.solve(dense, rhs)).max())
    assert iterations <= len(dense), "CG converges in at most n steps (in exact arithmetic)"


def test_cg_iterates_are_the_textbook_iterates(system):
    dense, A, diag = system
    rhs = np.random.default_rng(2).normal(size=len(dense))
    x, iterations = block_cg(A, diag, rhs.reshape(-1, 3), tol=1e-30, max_iter=7)
    assert iterations == 7, "the budget stops it"
    np.testing.assert_allclose(x.ravel(), reference_pcg(dense, rhs, 7), rtol=1e-10, atol=1e-12)


def test_refill_gathers_every_source_block_into_its_place():
    dense, rows, cols, blocks = block_spd_system(25, seed=3)
    A = bsr(25, rows, cols, blocks)
    # The same matrix given as many overlapping source blocks: each pattern entry split into three parts.
    rng = np.random.default_rng(4)
    weights = rng.dirichlet(np.ones(3), size=len(rows))
    src_rows, src_cols = np.repeat(rows, 3), np.repeat(cols, 3)
    src_blocks = (blocks[:, None] * weights[:, :, None, None]).reshape(-1, 3, 3)
    shuffle = rng.permutation(len(src_rows))
    src_rows, src_cols, src_blocks = src_rows[shuffle], src_cols[shuffle], src_blocks[shuffle]
    nnz = A.nnz
    dest, order, diag = linalg.refill_plan(src_rows, src_cols, A.offsets.numpy()[:26], A.columns.numpy()[:nnz])
    out = wp.zeros(nnz, dtype=wp.mat33d, device=DEV)
    wp.launch(
        linalg.gather_blocks,
        nnz,
        [wp.array(dest, dtype=int, device=DEV), wp.array(order, dtype=int, device=DEV), wp.array(src_blocks, dtype=wp.mat33d, device=DEV), out],
        device=DEV,
    )
    np.testing.assert_allclose(out.numpy(), A.values.numpy()[:nnz], atol=1e-12)
    diag_blocks = out.numpy()[diag]
    np.testing.assert_allclose(diag_blocks, [dense[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] for i in range(25)], atol=1e-12)
    with pytest.raises(ValueError, match="outside"):
        linalg.refill_plan(np.array([0]), np.array([24]), A.offsets.numpy()[:26], A.columns.numpy()[:nnz])


@pytest.mark.parametrize("kernel", ["bsr_matvec_dot", "bsr_matvec_dot_lanes"])
def test_matvec_kernels_multiply_and_accumulate_the_dot(system, kernel):
    dense, A, _ = system
    p_np = np.random.default_rng(5).normal(size=len(dense))
    p = wp.array(p_np.reshape(-1, 3), dtype=wp.vec3d, device=DEV)
    Ap = wp.zeros_like(p)
    cg = wp.array(np.full(linalg.N_CG_SCALARS, 0.25), dtype=wp.float64, device=DEV)  # PAP accumulates onto 0.25
    inputs = [A.offsets, A.columns, A.values, p, Ap, cg]
    if kernel == "bsr_matvec_dot_lanes":  # on the CPU a tiled launch has one thread per block
        wp.launch_tiled(linalg.bsr_matvec_dot_lanes, dim=[A.nrow], inputs=inputs, block_dim=linalg.MATVEC_LANES, device=DEV)
    else:
        wp.launch(linalg.bsr_matvec_dot, A.nrow, inputs, device=DEV)
    np.testing.assert_allclose(Ap.numpy().ravel(), dense @ p_np, rtol=1e-12, atol=1e-12)
    assert cg.numpy()[linalg.PAP] == pytest.approx(0.25 + p_np @ dense @ p_np, rel=1e-12)
