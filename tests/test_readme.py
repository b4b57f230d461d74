"""The README is for users: short, and every Python example in it runs on its own.

Each ```python block of README.md runs as a script in a fresh temporary folder (a subprocess, the
repository on PYTHONPATH as in a clean clone, nothing copied), with the repository-relative paths
``"assets/..."`` pointed at this repository's assets folder; it must exit with status 0.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MAX_LINES = 260
"""The README stays a page a user reads through (250 until the study's table and plot joined it, #15)."""
BLOCK = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)
ASSET = re.compile(r"""(["'])assets/""")


def python_blocks() -> list[str]:
    return BLOCK.findall(README.read_text(encoding="utf-8"))


def block_id(code: str) -> str:
    """The block's first line that is not an import, for the test's name."""
    lines = [line for line in code.splitlines() if line.strip() and not line.startswith(("import ", "from "))]
    return (lines[0] if lines else "empty")[:40]


def test_readme_is_short() -> None:
    n = len(README.read_text(encoding="utf-8").splitlines())
    assert n <= MAX_LINES, f"README.md has {n} lines, more than {MAX_LINES}: move detail to docs/"


def test_readme_has_examples_and_their_files() -> None:
    blocks = python_blocks()
    assert len(blocks) >= 5
    for code in blocks:
        assert re.search(r"^(import softhand as sh|from softhand[.\w]* import \w+)$", code, re.MULTILINE), f"a block does not import softhand:\n{code}"
        for name in re.findall(r"""["']assets/([^"']+)["']""", code):
            assert (ROOT / "assets" / name).is_file(), f"README example reads assets/{name}, which is not in the repository"


@pytest.mark.parametrize("code", python_blocks(), ids=[f"{k}-{block_id(c)}" for k, c in enumerate(python_blocks())])
def test_readme_block_runs_alone(code: str, tmp_path: Path) -> None:
    script = tmp_path / "example.py"
    script.write_text(ASSET.sub(lambda m: m.group(1) + (ROOT / "assets").as_posix() + "/", code), encoding="utf-8")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    env.setdefault("MPLBACKEND", "Agg")
    result = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, f"README block failed (exit {result.returncode}):\n{code}\n--- stderr ---\n{result.stderr[-3000:]}"


def test_the_readmes_floor_term_is_the_real_one(hand) -> None:
    """The README's "Adding an energy term" example, run as the solver runs a term: its new lag, Hessian
    pattern and energy equal those of softhand.sim.terms.FloorContact for a box pressed into the floor."""
    import numpy as np
    import warp as wp

    import softhand as sh

    (code,) = [c for c in python_blocks() if "class FloorContact(EnergyTerm)" in c]
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    box = sh.Box(half_extents=(0.02, 0.02, 0.02), mass=0.05, position=(0.0, 0.019, -0.12))  # 1 mm into the floor
    sim = sh.Simulator(hand, objects=[box])
    real = sim._solver.term("floor")
    mine = namespace["FloorContact"](real.ctx, real.samples)
    lag = mine.new_lag()
    assert [a.shape for a in lag] == [a.shape for a in real.new_lag()]
    for got, want in zip(mine.hessian_pattern(), real.hessian_pattern()):
        np.testing.assert_array_equal(got, want)
    lag.force.assign(np.full(real.count, 0.5))  # N, so that friction counts
    lag.anchor.assign(real.samples.local.numpy() + [0.0, 0.0, -0.12])
    s = sim._state
    energies = []
    for term in (mine, real):
        out = wp.zeros(1, dtype=wp.float64, device="cpu")
        term.add_energy(s.x, s.com, s.rot, {"floor": lag}, wp.ones(1, dtype=int, device="cpu"), out)
        energies.append(out.numpy()[0])
    assert energies[0] == energies[1] > 0.0
