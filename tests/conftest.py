import numpy as np
import pytest
import warp as wp

import softhand as sh

DEVICES = ["cpu"] + ([f"cuda:{k}" for k in range(wp.get_cuda_device_count())] if wp.is_cuda_available() else [])
"""Every Warp device here: tests that take a ``device`` argument run on each (as newton's
``add_function_test(devices=...)``), so the CUDA-only paths (tiled CG, multi-row mat-vec, the one-launch
energy) are tested wherever a GPU is present."""


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    if "device" in metafunc.fixturenames:
        metafunc.parametrize("device", DEVICES)


@pytest.fixture(scope="session")
def hand() -> sh.Hand:
    """The shipped default right hand."""
    return sh.load_hand()


@pytest.fixture(scope="session")
def built_pair() -> tuple[sh.Hand, sh.Hand]:
    """Two freshly built coarse hands of different sizes and sides (about 10 s each)."""
    return sh.build_hand(0.16, "right", "coarse"), sh.build_hand(0.205, "left", "coarse")


def random_pose(hand: sh.Hand, rng: np.random.Generator) -> np.ndarray:
    """A pose with random root and joint angles drawn inside the limits."""
    lo, hi = hand.dof_limits[6:].T
    return np.concatenate([rng.normal(scale=0.1, size=3), rng.normal(size=3), rng.uniform(lo, hi)])
