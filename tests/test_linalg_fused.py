"""The fused one-launch CG (kernels.linalg.cg_fused) against the launch-per-iteration CG on real Newton
systems of the default hand: the same step to round-off, the same iteration counts and counters."""

import numpy as np
import pytest
import warp as wp

import softhand as sh
from kernels import linalg
from softhand.bench import fist_pose


def _solve(solver, fused: bool) -> dict:
    solver.fused_cg = fused
    solver.cg_int[linalg.CG_TOTAL : linalg.CG_TOTAL + 1].fill_(7)
    solver._linear_solve()
    return {
        "step": solver.step.numpy().copy(),
        "precond": solver.precond.numpy().copy(),
        "cg": solver.cg.numpy().copy(),
        "cg_int": solver.cg_int.numpy().copy(),
    }


@pytest.fixture(scope="module")
def systems(hand):
    """(solver, fused, unfused) on the Newton systems of a few frames of the fist cycle."""
    sim = sh.Simulator(hand, device="cpu")
    solver = sim._solver
    out = []
    for f in range(4):
        sim.set_target(fist_pose(hand, 0.3 * (f + 1)))
        sim.step()
        with wp.ScopedDevice("cpu"):
            solver._gradient_hessian()
            ref = _solve(solver, False)
            fused = _solve(solver, True)
        out.append((ref, fused))
    solver.fused_cg = sh.solver.FUSED_CG[False]
    return out


def test_fused_cg_same_step(systems):
    for ref, fused in systems:
        assert ref["cg_int"][linalg.CG_ITER] > 1
        scale = np.abs(ref["step"]).max()
        assert scale > 0.0
        np.testing.assert_allclose(fused["step"], ref["step"], rtol=0.0, atol=1e-9 * scale)
        np.testing.assert_allclose(fused["precond"], ref["precond"], rtol=1e-12, atol=0.0)


def test_fused_cg_same_counters_and_scalars(systems):
    for ref, fused in systems:
        np.testing.assert_array_equal(fused["cg_int"], ref["cg_int"])
        assert fused["cg_int"][linalg.CG_TOTAL] == 7 + fused["cg_int"][linalg.CG_ITER]
        assert fused["cg_int"][linalg.CG_CONTINUE] == 0
        np.testing.assert_allclose(fused["cg"], ref["cg"], rtol=1e-9, atol=0.0)


def test_fused_cg_budget_and_zero_rhs():
    """max_cg stops both at the budget; a zero gradient gives a zero step and no iteration."""
    hand = sh.load_hand(resolution="coarse")
    sim = sh.Simulator(hand, device="cpu", settings=sh.solver.SolverSettings(max_cg=3, cg_tol=1e-12))
    sim.set_target(fist_pose(hand, 0.5))
    sim.step()
    solver = sim._solver
    with wp.ScopedDevice("cpu"):
        solver._gradient_hessian()
        ref, fused = _solve(solver, False), _solve(solver, True)
        assert ref["cg_int"][linalg.CG_ITER] == fused["cg_int"][linalg.CG_ITER] == 3
        np.testing.assert_allclose(fused["step"], ref["step"], rtol=0.0, atol=1e-9 * np.abs(ref["step"]).max())
        solver.grad.zero_()
        for fused_cg in (False, True):
            out = _solve(solver, fused_cg)
            assert out["cg_int"][linalg.CG_ITER] == 0 and not out["step"].any()


def test_fused_cg_many_threads():
    """The block barriers of cg_fused, run with several threads (CPU blocks on): same solution as one."""
    rng = np.random.default_rng(0)
    n = 37
    # A banded SPD block matrix in BSR form: rows i with columns i-2..i+2.
    offsets, columns, blocks = [0], [], []
    for i in range(n):
        for j in range(max(0, i - 2), min(n, i + 3)):
            columns.append(j)
            blocks.append(np.eye(3) * (20.0 if i == j else 0.0) + 0.5 * (rng.standard_normal((3, 3)) if i != j else 0.0))
        offsets.append(len(columns))
    A = np.zeros((3 * n, 3 * n))
    for i in range(n):
        for k in range(offsets[i], offsets[i + 1]):
            A[3 * i : 3 * i + 3, 3 * columns[k] : 3 * columns[k] + 3] = blocks[k]
    A = 0.5 * (A + A.T)
    for i in range(n):
        for k in range(offsets[i], offsets[i + 1]):
            j = columns[k]
            blocks[k] = A[3 * i : 3 * i + 3, 3 * j : 3 * j + 3]
    diag = [offsets[i] + columns[offsets[i] : offsets[i + 1]].index(i) for i in range(n)]
    g = rng.standard_normal((n, 3))
    d = "cpu"
    arrays = [
        wp.array(np.array(offsets), dtype=int, device=d),
        wp.array(np.array(columns), dtype=int, device=d),
        wp.array(np.array(blocks), dtype=wp.mat33d, device=d),
        wp.array(np.array(diag), dtype=int, device=d),
        wp.array(g, dtype=wp.vec3d, device=d),
    ]
    results = []
    enabled = wp.config.enable_cpu_blocks
    try:
        for threads, cpu_blocks in ((1, False), (8, True)):
            wp.config.enable_cpu_blocks = cpu_blocks
            cg = np.zeros(linalg.N_CG_SCALARS)
            cg[linalg.TOL2] = 1e-20
            cg_int = np.zeros(linalg.N_CG_INTS, dtype=np.int32)
            cg_int[linalg.CG_MAX] = 200
            cg, cg_int = wp.array(cg, dtype=wp.float64, device=d), wp.array(cg_int, dtype=int, device=d)
            precond = wp.zeros(n, dtype=wp.mat33d, device=d)
            vecs = [wp.zeros(n, dtype=wp.vec3d, device=d) for _ in range(5)]
            wp.launch_tiled(linalg.cg_fused, dim=1, inputs=[*arrays, cg, cg_int, precond, *vecs], block_dim=threads, device=d)
            results.append((vecs[0].numpy(), int(cg_int.numpy()[linalg.CG_ITER])))
    finally:
        wp.config.enable_cpu_blocks = enabled
    x_ref = np.linalg.solve(A, -g.ravel()).reshape(n, 3)
    for x, iters in results:
        assert 1 < iters < 200
        np.testing.assert_allclose(x, x_ref, rtol=0.0, atol=1e-8 * np.abs(x_ref).max())
    np.testing.assert_allclose(results[1][0], results[0][0], rtol=0.0, atol=1e-12 * np.abs(x_ref).max())
