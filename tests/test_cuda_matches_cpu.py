"""The CUDA paths against the CPU's, on every CUDA device present (none here: the parameter set is
empty and pytest says so). The fist cycle has no contact, so the two differ only by the order of CUDA's
atomic sums (1.2e-10 m measured on an H100 and an H200 by benchmarks/cuda_check.py); it runs the
CUDA-only kernels of the solve (tiled CG, the multi-row mat-vec, the one-launch energy)."""

import numpy as np
import pytest

import softhand as sh
from softhand.study.bench import fist_pose, grasp_task

from .conftest import DEVICES


def fist(hand, device):
    sim = sh.Simulator(hand, device=device)
    for f in range(30):
        sim.set_target(fist_pose(hand, 0.5 - 0.5 * np.cos(2.0 * np.pi * f / 30)))
        sim.step()
    return sim.vertices()


@pytest.mark.parametrize("cuda", DEVICES[1:])
def test_the_fist_cycle_on_cuda_is_the_cpus_to_round_off(hand, cuda):
    np.testing.assert_allclose(fist(hand, cuda), fist(hand, "cpu"), rtol=0, atol=1e-7)


@pytest.mark.parametrize("cuda", DEVICES[1:])
def test_a_pinch_on_cuda_holds_the_cube_where_the_cpus_does(hand, cuda):
    ends = []
    for device in (cuda, "cpu"):
        plan, sim = grasp_task(hand, "pinch", device)
        sim.reset(plan.target(0.0))
        for f in range(int(1.4 / sim.dt)):  # through the close and into the lift
            sim.set_target(plan.target(f * sim.dt))
            sim.step()
        ends.append(sim.object_transforms()[0, :3, 3])
    assert ends[0][1] > 0.02 and np.linalg.norm(ends[0] - ends[1]) < 1e-3  # lifted, within 1 mm of the CPU's
