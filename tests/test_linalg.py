"""The block CG and the BSR refill (kernels/linalg.py) against dense numpy references."""

import numpy as np
import pytest
import warp as wp
import warp.sparse as wsp

from softhand.kernels import launch, linalg, worlds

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


def one_world(n_rows: int) -> worlds.WorldLayout:
    """The rows of a one-world system: every row a node's, one world of them."""
    return worlds.world_layout(n_rows, n_rows, 1)


def ones(n: int = 1) -> wp.array:
    """A per-world mask with every world (of ``n``) on."""
    return wp.ones(n, dtype=int, device=DEV)


def block_cg(A, diag_index, rhs: np.ndarray, tol: float, max_iter: int, unroll: int = 1):
    n = len(rhs)
    precond = wp.zeros(n, dtype=wp.mat33d, device=DEV)
    wp.launch(linalg.invert_blocks, n, [A.values, diag_index, one_world(n), ones(), precond], device=DEV)
    cg = linalg.BlockCG(n, max_iter, tol, DEV, unroll=unroll)
    x = wp.zeros(n, dtype=wp.vec3d, device=DEV)
    cg.launch(A, precond, wp.array(-rhs, dtype=wp.vec3d, device=DEV), x)
    counters = cg.counters.numpy()
    assert counters[linalg.CG_TOTAL, 0] == counters[linalg.CG_ITER, 0]
    assert cg.loop.numpy()[0] == 0, "the one world left the loop when its CG stopped"
    return x.numpy(), int(counters[linalg.CG_ITER, 0])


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


@pytest.mark.parametrize("unroll", [1, 3])
def test_cg_iterates_are_the_textbook_iterates(system, unroll):
    dense, A, diag = system
    rhs = np.random.default_rng(2).normal(size=len(dense))
    x, iterations = block_cg(A, diag, rhs.reshape(-1, 3), tol=1e-30, max_iter=7, unroll=unroll)
    assert iterations == 7, "the budget stops it, also inside a loop pass"
    np.testing.assert_allclose(x.ravel(), reference_pcg(dense, rhs, 7), rtol=1e-10, atol=1e-12)


def test_unrolled_passes_stop_where_the_tolerance_is_met(system):
    dense, A, diag = system
    rhs = np.random.default_rng(7).normal(size=len(dense)).reshape(-1, 3)
    x1, it1 = block_cg(A, diag, rhs, tol=1e-6, max_iter=500)
    x4, it4 = block_cg(A, diag, rhs, tol=1e-6, max_iter=500, unroll=4)
    assert it1 % 4 != 0, "the last pass has launches left over"
    assert it4 == it1
    np.testing.assert_array_equal(x4, x1)


def worlds_system(W: int, world_nodes: int, world_bodies: int):
    """A batch's system: W SPD worlds of ``world_nodes`` node rows and ``2 world_bodies`` body rows,
    laid out as a batch's (every world's nodes, then every world's body rows), as (A, diag, layout)."""
    n_nodes = W * world_nodes
    rows, cols, blocks = [], [], []
    for w in range(W):
        own = np.r_[w * world_nodes + np.arange(world_nodes), n_nodes + 2 * w * world_bodies + np.arange(2 * world_bodies)]
        _, r, c, b = block_spd_system(len(own), seed=w)
        rows.append(own[r]), cols.append(own[c]), blocks.append(b)
    rows, cols, n = np.concatenate(rows).astype(np.int32), np.concatenate(cols).astype(np.int32), n_nodes + 2 * W * world_bodies
    A = bsr(n, rows, cols, np.concatenate(blocks))
    _, _, diag = linalg.refill_plan(rows, cols, A.offsets.numpy()[: n + 1], A.columns.numpy()[: A.nnz])
    return A, wp.array(diag, dtype=int, device=DEV), worlds.world_layout(n_nodes, world_nodes, world_bodies)


@pytest.mark.skipif(not hasattr(wp.config, "enable_cpu_blocks"), reason="this Warp runs a CPU thread block as one thread")
@pytest.mark.parametrize("sizes, split", [((2, 40, 1), False), ((5, 12, 3), False), ((4, 64, 16), False), ((5, 12, 3), True), ((4, 64, 16), True)])
def test_the_cuda_kernels_on_cpu_thread_blocks_solve_each_world_as_the_plain_kernels(sizes, split, monkeypatch):
    """The CUDA path of BlockCG (tiled begin, update and mat-vec; a block of one world sums before one
    atomic add, a block across worlds adds row by row, a stopped world's blocks return) run on the CPU
    with real thread blocks (``wp.config.enable_cpu_blocks``), against the plain CPU kernels: the same
    iterations per world and x to 1e-12. Worlds stop at other tolerances and budgets, one is inactive;
    in (2, 40, 1) a 32-row block runs from world 0's nodes through world 1's to world 0's body rows.
    With ``split`` the rows longer than the worlds' first rows are taken by the long-row launch."""
    W, world_nodes, world_bodies = sizes
    A, diag, layout = worlds_system(*sizes)
    n = A.nrow
    offsets = A.offsets.numpy()[: n + 1]
    lengths = np.diff(offsets)
    row_offsets = None
    if split:
        monkeypatch.setattr(linalg, "LONG_ROW", int(lengths[np.arange(W) * world_nodes].max()))
        row_offsets = offsets
        assert 0 < len(linalg.long_rows(offsets)) < n
    rhs = wp.array(np.random.default_rng(4).normal(size=(n, 3)), dtype=wp.vec3d, device=DEV)
    active = np.ones(W, dtype=np.int32)
    active[-1] = W < 3  # the last of three or more worlds takes no part

    def solve(cuda_path: bool):
        monkeypatch.setattr(linalg, "is_cuda", lambda device: cuda_path)
        monkeypatch.setattr(wp.config, "enable_cpu_blocks", cuda_path)
        precond = wp.zeros(n, dtype=wp.mat33d, device=DEV)
        wp.launch(linalg.invert_blocks, n, [A.values, diag, layout, ones(W), precond], device=DEV, block_dim=1)
        cg = linalg.BlockCG(n, 40, 1e-2, DEV, matvec_lanes=32, layout=layout, count=W, row_offsets=row_offsets, long_lanes=16)
        scalars, counters = cg.scalars.numpy(), cg.counters.numpy()
        scalars[linalg.TOL2] = 10.0 ** (-2.0 * (2 + np.arange(W) % 4))
        counters[linalg.CG_MAX] = 6 + 5 * np.arange(W)[::-1]
        cg.scalars.assign(scalars), cg.counters.assign(counters)
        x = wp.array(np.full((n, 3), 7.0), dtype=wp.vec3d, device=DEV)
        cg.launch(A, precond, rhs, x, wp.array(active, dtype=int, device=DEV))
        assert cg.loop.numpy()[0] == 0, "every world left the loop"
        return x.numpy(), cg.counters.numpy()[linalg.CG_ITER]

    want_x, want_iterations = solve(False)
    got_x, got_iterations = solve(True)
    np.testing.assert_array_equal(got_iterations[active == 1], want_iterations[active == 1])
    assert len(set(want_iterations[active == 1])) > 1, "the worlds stop at different iterations"
    np.testing.assert_allclose(got_x, want_x, rtol=0, atol=1e-12 * np.abs(want_x).max())
    if not active[-1]:
        idle = np.r_[(W - 1) * world_nodes : W * world_nodes, layout.n_nodes + 2 * (W - 1) * world_bodies : n]
        assert np.all(got_x[idle] == 7.0), "the inactive world's x is left as it was"


@pytest.mark.skipif(not hasattr(wp.config, "enable_cpu_blocks"), reason="this Warp runs a CPU thread block as one thread")
def test_a_float32_copy_of_the_matrix_leaves_the_solve_within_its_tolerance(monkeypatch):
    """CUDA's mat-vecs on the float32 copy of the matrix (float32_copy, in the worlds due only), run on
    CPU thread blocks: the float64 solve's iterations, and its x to 1e-5 of x's size."""
    W, world_nodes, world_bodies = 3, 40, 2
    A, diag, layout = worlds_system(W, world_nodes, world_bodies)
    n, nnz = A.nrow, A.nnz
    due = wp.array([1, 0, 1], dtype=int, device=DEV)
    copy = wp.array(np.full((nnz, 3, 3), 5.0), dtype=wp.mat33f, device=DEV)
    wp.launch(linalg.float32_copy, nnz, [A.values, A.columns, layout, due, copy], device=DEV)
    world_of_block = np.array([w for w in range(W) for _ in range(world_nodes)] + [w for w in range(W) for _ in range(2 * world_bodies)])
    in_world_1 = world_of_block[A.columns.numpy()[:nnz]] == 1
    np.testing.assert_array_equal(copy.numpy()[in_world_1], 5.0)
    np.testing.assert_allclose(copy.numpy()[~in_world_1], A.values.numpy()[:nnz][~in_world_1], rtol=1e-7)
    wp.launch(linalg.float32_copy, nnz, [A.values, A.columns, layout, ones(W), copy], device=DEV)
    monkeypatch.setattr(linalg, "is_cuda", lambda device: True)
    monkeypatch.setattr(wp.config, "enable_cpu_blocks", True)
    rhs = wp.array(np.random.default_rng(5).normal(size=(n, 3)), dtype=wp.vec3d, device=DEV)
    precond = wp.zeros(n, dtype=wp.mat33d, device=DEV)
    wp.launch(linalg.invert_blocks, n, [A.values, diag, layout, ones(W), precond], device=DEV, block_dim=1)

    def solve(values):
        cg = linalg.BlockCG(n, 60, 1e-6, DEV, matvec_lanes=32, layout=layout, count=W)
        x = wp.zeros(n, dtype=wp.vec3d, device=DEV)
        cg.launch(A, precond, rhs, x, values=values)
        return x.numpy(), cg.counters.numpy()[linalg.CG_ITER]

    want_x, want_iterations = solve(None)
    got_x, got_iterations = solve(copy)
    np.testing.assert_array_equal(got_iterations, want_iterations)
    assert np.abs(got_x - want_x).max() <= 1e-5 * np.abs(want_x).max()
    assert np.abs(got_x - want_x).max() > 0, "the copy is float32"


@pytest.mark.parametrize("kernel", ["gather_blocks", "gather_blocks_lanes"])
def test_refill_gathers_every_source_block_into_its_place(kernel):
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
    inputs = [wp.array(dest, dtype=int, device=DEV), wp.array(order, dtype=int, device=DEV), wp.array(src_blocks, dtype=wp.mat33d, device=DEV)]
    inputs += [A.columns, one_world(25), ones(), out]
    if kernel == "gather_blocks_lanes":  # on the CPU a tiled launch has one thread per block
        wp.launch_tiled(linalg.gather_blocks_lanes, dim=[nnz], inputs=inputs, block_dim=8, device=DEV)
    else:
        wp.launch(linalg.gather_blocks, nnz, inputs, device=DEV)
    np.testing.assert_allclose(out.numpy(), A.values.numpy()[:nnz], atol=1e-12)
    diag_blocks = out.numpy()[diag]
    np.testing.assert_allclose(diag_blocks, [dense[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] for i in range(25)], atol=1e-12)
    with pytest.raises(ValueError, match="outside"):
        linalg.refill_plan(np.array([0]), np.array([24]), A.offsets.numpy()[:26], A.columns.numpy()[:nnz])


def test_a_refill_from_kept_partial_sums_adds_up_as_the_whole_refill():
    """The solver refills the matrix from each block's sum of the skin's elastic blocks (the first
    sources, summed where they were recomputed) and the other terms' blocks (``linalg.Refill``): bit
    for bit the sums of one refill of every source, and the partial sums are kept where a world's
    elastic blocks are not due."""
    dense, rows, cols, blocks = block_spd_system(25, seed=5)
    A = bsr(25, rows, cols, blocks)
    rng = np.random.default_rng(6)
    src_rows, src_cols = np.repeat(rows, 4), np.repeat(cols, 4)
    src_blocks = rng.normal(size=(len(src_rows), 3, 3))
    shuffle = rng.permutation(len(src_rows))
    src_rows, src_cols = src_rows[shuffle], src_cols[shuffle]
    nnz = A.nnz
    offsets, columns = A.offsets.numpy()[:26], A.columns.numpy()[:nnz]
    n = len(src_rows)
    values = wp.array(np.concatenate([src_blocks, np.zeros((nnz, 3, 3))]), dtype=wp.mat33d, device=DEV)
    sums = values[n:]
    first, rest = np.arange(n // 2), np.arange(n // 2, n)
    partial = linalg.Refill(first, src_rows[first], src_cols[first], offsets, columns, DEV)
    pattern_rows = np.repeat(np.arange(25), np.diff(offsets))
    sources = np.concatenate([n + np.arange(nnz), rest])
    split = linalg.Refill(sources, np.concatenate([pattern_rows, src_rows[rest]]), np.concatenate([columns, src_cols[rest]]), offsets, columns, DEV)
    whole = linalg.Refill(np.arange(n), src_rows, src_cols, offsets, columns, DEV)
    want, got = wp.zeros(nnz, dtype=wp.mat33d, device=DEV), wp.zeros(nnz, dtype=wp.mat33d, device=DEV)
    whole.launch(values, A.columns, one_world(25), ones(), want)
    partial.launch(values, A.columns, one_world(25), ones(), sums)
    split.launch(values, A.columns, one_world(25), ones(), got)
    np.testing.assert_array_equal(got.numpy(), want.numpy())
    kept = sums.numpy().copy()
    partial.launch(values, A.columns, one_world(25), wp.zeros(1, dtype=int, device=DEV), sums)
    np.testing.assert_array_equal(sums.numpy(), kept)


@pytest.mark.parametrize("kernel", ["cg_matvec", "cg_matvec_rows"])
def test_matvec_kernels_multiply_gather_the_dot_and_close_the_iteration(system, kernel):
    dense, A, _ = system
    u_np = np.random.default_rng(5).normal(size=len(dense))
    u = wp.array(u_np.reshape(-1, 3), dtype=wp.vec3d, device=DEV)
    w = wp.zeros_like(u)
    it = 4
    scalars = np.full((linalg.N_CG_SCALARS, 1), 0.25)  # u.w adds onto 0.25
    scalars[linalg.slot(it + 1) + linalg.RR] = 2.0
    scalars[linalg.TOL2], scalars[linalg.RR_START] = 1.0, 1.0  # r.r = 2 > 1: go on
    scalars = wp.array(scalars, dtype=wp.float64, device=DEV)
    counters = np.zeros((linalg.N_CG_INTS, 1), dtype=np.int32)
    counters[linalg.CG_ITER_MATVEC], counters[linalg.CG_MAX], counters[linalg.CG_TOTAL] = it, 30, 7
    counters[linalg.CG_ACTIVE] = 1
    counters = wp.array(counters, dtype=int, device=DEV)
    loop = wp.ones(1, dtype=int, device=DEV)  # the one world's CG goes on
    inputs = [A.offsets, A.columns, A.values, u, one_world(A.nrow), scalars, counters, loop, w]
    if kernel == "cg_matvec_rows":  # on the CPU a tiled launch has one thread per block
        wp.launch_tiled(linalg.matvec_rows_kernel(1, 1), dim=[A.nrow], inputs=[A.nrow, A.nrow, *inputs], block_dim=1, device=DEV)
    else:
        wp.launch(linalg.cg_matvec, A.nrow, inputs, device=DEV)
    np.testing.assert_allclose(w.numpy().ravel(), dense @ u_np, rtol=1e-12, atol=1e-12)
    out = scalars.numpy()[:, 0]
    assert out[linalg.slot(it + 1) + linalg.DELTA] == pytest.approx(0.25 + u_np @ dense @ u_np, rel=1e-12)
    assert out[linalg.GAMMA_PREV] == 0.25, "the retired sums' r.u"
    np.testing.assert_array_equal(out[linalg.slot(it) : linalg.slot(it) + 3], 0.0)
    c = counters.numpy()[:, 0]
    assert (c[linalg.CG_ITER], c[linalg.CG_TOTAL], c[linalg.CG_CONTINUE]) == (it + 1, 8, 1)
    assert loop.numpy()[0] == 1, "a world that goes on stays in the loop"


@pytest.mark.parametrize("kernel", ["cg_update", "cg_update_lanes"])
def test_update_kernels_take_the_textbook_step(kernel):
    rng = np.random.default_rng(6)
    n = 13
    w, x, r, u, p, s = (rng.normal(size=(n, 3)) for _ in range(6))
    precond = rng.normal(size=(n, 3, 3))
    it, gamma, delta, gamma_prev, alpha_prev = 3, 2.0, 5.0, 4.0, 0.5
    scalars = np.zeros((linalg.N_CG_SCALARS, 1))
    scalars[linalg.slot(it) + linalg.GAMMA], scalars[linalg.slot(it) + linalg.DELTA] = gamma, delta
    scalars[linalg.GAMMA_PREV], scalars[linalg.ALPHA + (it + 1) % 2] = gamma_prev, alpha_prev
    counters = np.zeros((linalg.N_CG_INTS, 1), dtype=np.int32)
    counters[linalg.CG_ITER], counters[linalg.CG_CONTINUE] = it, 1
    dev = {k: wp.array(v, dtype=wp.vec3d, device=DEV) for k, v in dict(w=w, x=x, r=r, u=u, p=p, s=s).items()}
    sc, co = wp.array(scalars, dtype=wp.float64, device=DEV), wp.array(counters, dtype=int, device=DEV)
    vectors = [wp.array(precond, dtype=wp.mat33d, device=DEV), one_world(n), sc, co, *dev.values()]
    if kernel == "cg_update_lanes":  # on the CPU a tiled launch has one thread per block
        wp.launch_tiled(linalg.cg_update_lanes, dim=[n], inputs=[n, *vectors], block_dim=32, device=DEV)
    else:
        wp.launch(linalg.cg_update, n, vectors, device=DEV)
    beta = gamma / gamma_prev
    alpha = gamma / (delta - beta * gamma / alpha_prev)
    p_new, s_new = u + beta * p, w + beta * s
    r_new = r - alpha * s_new
    u_new = np.einsum("nij,nj->ni", precond, r_new)
    for name, want in dict(p=p_new, s=s_new, x=x + alpha * p_new, r=r_new, u=u_new).items():
        np.testing.assert_allclose(dev[name].numpy(), want, rtol=1e-12, atol=1e-12, err_msg=name)
    out = sc.numpy()[:, 0]
    assert out[linalg.slot(it + 1) + linalg.GAMMA] == pytest.approx(np.sum(r_new * u_new), rel=1e-12)
    assert out[linalg.slot(it + 1) + linalg.RR] == pytest.approx(np.sum(r_new * r_new), rel=1e-12)
    assert out[linalg.ALPHA + it % 2] == pytest.approx(alpha, rel=1e-14)
    assert co.numpy()[linalg.CG_ITER_MATVEC, 0] == it
    assert co.numpy()[linalg.CG_ACTIVE, 0] == 1, "the mat-vec that follows runs"


@pytest.mark.parametrize("kernel", ["cg_update", "cg_update_lanes", "cg_matvec", "cg_matvec_rows"])
def test_iteration_kernels_do_nothing_once_cg_has_stopped(system, kernel):
    dense, A, _ = system
    n = A.nrow
    rng = np.random.default_rng(8)
    vectors = {name: wp.array(rng.normal(size=(n, 3)), dtype=wp.vec3d, device=DEV) for name in "wxrups"}
    before = {name: v.numpy() for name, v in vectors.items()}
    scalars = wp.array(rng.normal(size=(linalg.N_CG_SCALARS, 1)), dtype=wp.float64, device=DEV)
    scalars_before = scalars.numpy()
    counters = np.zeros((linalg.N_CG_INTS, 1), dtype=np.int32)
    counters[linalg.CG_ITER], counters[linalg.CG_ITER_MATVEC], counters[linalg.CG_MAX] = 5, 4, 30
    counters[linalg.CG_ACTIVE] = 1 if kernel.startswith("cg_update") else 0  # what the update would have passed on
    counters = wp.array(counters, dtype=int, device=DEV)
    loop = wp.zeros(1, dtype=int, device=DEV)  # the one world has left the loop
    v = vectors
    if kernel.startswith("cg_update"):
        precond = wp.array(rng.normal(size=(n, 3, 3)), dtype=wp.mat33d, device=DEV)
        inputs = [precond, one_world(n), scalars, counters, v["w"], v["x"], v["r"], v["u"], v["p"], v["s"]]
        if kernel == "cg_update_lanes":
            wp.launch_tiled(linalg.cg_update_lanes, dim=[n], inputs=[n, *inputs], block_dim=32, device=DEV)
        else:
            wp.launch(linalg.cg_update, n, inputs, device=DEV)
    else:
        inputs = [A.offsets, A.columns, A.values, v["u"], one_world(n), scalars, counters, loop, v["w"]]
        if kernel == "cg_matvec_rows":
            wp.launch_tiled(linalg.matvec_rows_kernel(1, 1), dim=[n], inputs=[n, n, *inputs], block_dim=1, device=DEV)
        else:
            wp.launch(linalg.cg_matvec, n, inputs, device=DEV)
    for name, vec in vectors.items():
        np.testing.assert_array_equal(vec.numpy(), before[name], err_msg=name)
    np.testing.assert_array_equal(scalars.numpy(), scalars_before)
    c = counters.numpy()[:, 0]
    assert (c[linalg.CG_ITER], c[linalg.CG_ITER_MATVEC], c[linalg.CG_ACTIVE]) == (5, 4, 0)
    assert loop.numpy()[0] == 0, "a stopped world does not leave the loop again"


def test_lanes_leave_each_thread_a_few_entries_of_the_longest_row():
    assert launch.lanes_for(68, 6, 32, 256) == 32  # the hand's mat-vec
    assert launch.lanes_for(700, 6, 32, 256) == 128  # a scene with an object
    assert launch.lanes_for(94, 12, 8, 128) == 8
    assert launch.lanes_for(10**6, 6, 32, 256) == 256


def test_a_batch_whose_rows_fill_the_gpu_gives_each_row_fewer_threads():
    one_hand, batch = 1185, 1024 * 1185  # the default hand's block rows, alone and in 1,024 worlds
    assert launch.batch_lanes(32, one_hand, 4) == 32
    lanes = launch.batch_lanes(32, batch, 4)
    assert lanes == 4 and batch * lanes > launch.SATURATING_THREADS, "never below the floor"
    assert launch.batch_lanes(32, 16 * 1185, 4) * 16 * 1185 <= launch.SATURATING_THREADS


def test_the_mat_vec_split_gives_an_objects_long_rows_their_own_launch():
    lengths = np.r_[np.full(100, 11), 68, 1500, 1500, np.full(50, 11)]  # hand rows, a cube's two rows
    offsets = np.r_[0, np.cumsum(lengths)]
    lanes, long_lanes = linalg.matvec_lanes(offsets)
    assert lanes == 32 and long_lanes == 256
    np.testing.assert_array_equal(linalg.long_rows(offsets), [101, 102])
    lanes, _ = linalg.matvec_lanes(offsets[:101])
    assert lanes == 32 and len(linalg.long_rows(offsets[:101])) == 0
