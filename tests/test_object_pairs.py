"""Contact between rigid objects: finite differences of the pair terms, stacking, rolling off, and
objects that start inside something."""

import warnings

import numpy as np
import pytest
import warp as wp

import softhand as sh
from softhand.hand.kinematics import exp_so3
from softhand.kernels import object_contact, object_pair_contact

DEV = "cpu"


def pair_case(seed, friction=True):
    """Three overlapping bodies (a box, a sphere, a capsule) with four samples each, against the two
    other bodies: 24 pairs at random depths, anchors and lagged normal forces."""
    rng = np.random.default_rng(seed)
    com = np.array([[0.0, 0.0, 0.0], [0.012, 0.0, 0.0], [0.0, 0.012, 0.0]]) + rng.normal(scale=1e-3, size=(3, 3))
    rot = np.stack([exp_so3(rng.normal(scale=0.5, size=3)) for _ in range(3)])
    sample_body = np.repeat(np.arange(3), 4).astype(np.int32)
    sample_local = rng.normal(scale=0.008, size=(12, 3))
    pairs = [(s, o) for s in range(12) for o in range(3) if o != sample_body[s]]
    pair_sample, pair_object = (np.array(c, dtype=np.int32) for c in zip(*pairs))
    n = len(pairs)
    p = com[sample_body[pair_sample]] + np.einsum("kij,kj->ki", rot[sample_body[pair_sample]], sample_local[pair_sample])
    local = np.einsum("kji,kj->ki", rot[pair_object], p - com[pair_object])
    normal = rng.normal(size=(n, 3))
    return {
        "pair_sample": pair_sample, "pair_object": pair_object, "sample_body": sample_body, "sample_local": sample_local,
        "kind": np.array([object_contact.BOX, object_contact.SPHERE, object_contact.CAPSULE], dtype=np.int32),
        "size": np.array([[0.01, 0.008, 0.006], [0.01, 0.0, 0.0], [0.004, 0.006, 0.0]]),
        "stiffness": rng.uniform(1000.0, 5000.0, 12), "friction": rng.uniform(0.2, 1.0, n),
        "lam": np.where(rng.random(n) < 0.7, rng.uniform(0.01, 0.1, n), 0.0) * friction,
        "normal": normal / np.linalg.norm(normal, axis=1, keepdims=True),
        "anchor": local + rng.normal(scale=2e-4, size=(n, 3)),  # some offsets below eps, some beyond
    }, com, rot  # fmt: skip


def pair_terms(c, com, rot, eps=1e-4):
    """(energy, gradient over the bodies' 6 unknowns, dense Hessian from the 16 blocks per pair)."""
    n = len(c["pair_sample"])
    args = [
        wp.array(c["pair_sample"], dtype=int, device=DEV), wp.array(c["pair_object"], dtype=int, device=DEV),
        wp.array(c["sample_body"], dtype=int, device=DEV), wp.array(c["sample_local"], dtype=wp.vec3d, device=DEV),
        wp.array(np.arange(3), dtype=int, device=DEV), wp.array(c["kind"], dtype=int, device=DEV),
        wp.array(c["size"], dtype=wp.vec3d, device=DEV), wp.zeros(3, dtype=wp.uint64, device=DEV),
        wp.zeros(3, dtype=wp.vec3d, device=DEV), wp.array(c["stiffness"], dtype=wp.float64, device=DEV),
        wp.array(c["friction"], dtype=wp.float64, device=DEV), eps, wp.array(c["lam"], dtype=wp.float64, device=DEV),
        wp.array(c["normal"], dtype=wp.vec3d, device=DEV), wp.array(c["anchor"], dtype=wp.vec3d, device=DEV),
        wp.array(com, dtype=wp.vec3d, device=DEV), wp.array(rot, dtype=wp.mat33d, device=DEV),
    ]  # fmt: skip
    energy = wp.zeros(1, dtype=wp.float64, device=DEV)
    world_bodies = 3  # one world of the three bodies
    active = wp.ones(1, dtype=int, device=DEV)
    wp.launch(object_pair_contact.object_pair_energy, n, [*args[:12], world_bodies, *args[12:], active, energy], device=DEV)
    grad = wp.zeros(6, dtype=wp.vec3d, device=DEV)
    hess = wp.zeros(16 * n, dtype=wp.mat33d, device=DEV)
    wp.launch(object_pair_contact.object_pair_gradient_hessian, n, [*args[:12], 0, world_bodies, *args[12:], active, grad, hess], device=DEV)
    H = np.zeros((18, 18))
    blocks = hess.numpy().reshape(n, 4, 4, 3, 3)
    for k in range(n):
        a, b = c["sample_body"][c["pair_sample"][k]], c["pair_object"][k]
        slots = (2 * a, 2 * a + 1, 2 * b, 2 * b + 1)
        for i in range(4):
            for j in range(4):
                H[3 * slots[i] : 3 * slots[i] + 3, 3 * slots[j] : 3 * slots[j] + 3] += blocks[k, i, j]
    return energy.numpy()[0], grad.numpy().ravel(), H, blocks


def energy_moved(c, com, rot, delta):
    d = delta.reshape(3, 2, 3)
    return pair_terms(c, com + d[:, 0], np.stack([exp_so3(d[b, 1]) @ rot[b] for b in range(3)]))[0]


@pytest.mark.parametrize("seed", range(3))
def test_object_pair_gradient_matches_finite_differences_and_the_blocks_are_psd(seed):
    c, com, rot = pair_case(seed)
    energy, grad, H, blocks = pair_terms(c, com, rot)
    assert energy > 0.0
    h = 1e-8
    g_fd = np.array([(energy_moved(c, com, rot, h * e) - energy_moved(c, com, rot, -h * e)) / (2 * h) for e in np.eye(18)])
    np.testing.assert_allclose(grad, g_fd, atol=2e-6 * np.abs(g_fd).max())
    for b in blocks:
        Hk = b.transpose(0, 2, 1, 3).reshape(12, 12)
        assert np.allclose(Hk, Hk.T, atol=1e-12 * max(1.0, np.abs(Hk).max()))
        assert np.linalg.eigvalsh(Hk).min() > -1e-9 * max(1.0, np.abs(Hk).max())


def test_object_pair_translation_hessian_is_exact_without_friction():
    """Without friction and without rotation the penalty of a sample in a box is k/2 (n . w)^2 with a
    fixed face normal: the translation blocks are the exact Hessian (central differences of the
    gradient), for the pairs whose sample lies inside a box's face region."""
    c, com, rot = pair_case(0, friction=False)
    in_box = c["pair_object"] == 0
    c = {**c, **{k: c[k][in_box] for k in ("pair_sample", "pair_object", "friction", "lam", "normal", "anchor")}}
    _, _, H, _ = pair_terms(c, com, rot)
    h = 1e-7
    for col in (0, 1, 2, 6, 7, 8):  # box and sphere translations
        e = np.zeros(18)
        e[col] = h
        d = e.reshape(3, 2, 3)
        gp = pair_terms(c, com + d[:, 0], rot)[1]
        gm = pair_terms(c, com - d[:, 0], rot)[1]
        fd = (gp - gm) / (2 * h)
        rows = [0, 1, 2, 6, 7, 8]
        np.testing.assert_allclose(H[rows, col], fd[rows], atol=1e-6 * np.abs(H).max())


def settle(objects, frames=90):
    hand = sh.load_hand(resolution="coarse")
    q = hand.zero_pose()
    q[1] = 0.3  # the hand far above the objects
    sim = sh.Simulator(hand, objects=objects)
    sim.reset(q)
    path, stats = [], []
    for _ in range(frames):
        sim.step()
        path.append(sim.object_transforms()[:, :3, 3].copy())
        stats.append(sim.stats)
    return np.array(path), stats


def test_a_cube_stacked_on_a_cube_stays_on_it():
    """A 2 cm, 20 g cube set 0.5 mm above a 4 cm, 100 g one: it lands and stays (measured: 50.0 mm up,
    13 um deep)."""
    bottom = sh.Box(half_extents=(0.02,) * 3, mass=0.1, position=(0.0, 0.02, -0.3))
    top = sh.Box(half_extents=(0.01,) * 3, mass=0.02, position=(0.005, 0.0505, -0.3))
    path, stats = settle([bottom, top])
    assert np.all(np.abs(path[:, 1, 1] - 0.05) < 2e-4), "the top cube neither sinks in nor falls"
    assert np.linalg.norm(path[-1, 1] - path[10, 1]) < 1e-4
    assert max(s["max_penetration"] for s in stats[10:]) < 2e-4
    assert all(s["converged"] for s in stats)


def test_a_ball_set_past_a_boxs_edge_rolls_off_onto_the_floor():
    """A 1 cm ball whose centre is 4 mm past the edge of a 4 cm box's top: it tips over the edge,
    rolls off and ends on the floor beside the box."""
    box = sh.Box(half_extents=(0.02,) * 3, mass=0.1, position=(0.0, 0.02, -0.3))
    ball = sh.Sphere(radius=0.01, mass=0.01, position=(0.024, 0.0505, -0.3))
    path, _ = settle([box, ball], frames=120)
    assert path[-1, 1, 1] == pytest.approx(0.01, abs=3e-4), "on the floor"
    assert path[-1, 1, 0] > 0.02 + 0.005, "beside the box, not inside it"
    assert np.linalg.norm(path[-1, 0] - path[0, 0]) < 2e-3, "the box hardly moves"


def test_objects_started_inside_each_other_or_the_floor_warn_and_heavy_ones_resting_do_not():
    hand = sh.load_hand(resolution="coarse")
    q = hand.zero_pose()
    q[1] = 0.3
    scenes = {
        "overlapping": [sh.Box(half_extents=(0.01,) * 3, position=(0.0, 0.01, -0.3)), sh.Box(half_extents=(0.01,) * 3, position=(0.0, 0.015, -0.3))],
        "below the floor": [sh.Box(half_extents=(0.01,) * 3, position=(0.0, -0.01, -0.3))],
    }
    for name, objects in scenes.items():
        sim = sh.Simulator(hand, objects=objects)
        sim.reset(q)
        with pytest.warns(RuntimeWarning, match="another object"):
            sim.step()
    heavy = sh.Simulator(hand, objects=[sh.Box(half_extents=(0.05,) * 3, mass=1000.0, position=(0.0, 0.05, -0.3))])
    heavy.reset(q)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for _ in range(30):
            heavy.step()
    assert heavy.stats["max_penetration"] < 2e-4  # a tonne sinks at most 0.1 mm (RESTING_DEPTH)
