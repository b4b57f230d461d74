"""Rigid objects in the solve and their floor contact: finite differences and analytic friction cases."""

import warnings

import numpy as np
import pytest
import warp as wp

import softhand as sh
from softhand.hand.kinematics import exp_so3, left_jacobian_so3
from softhand.kernels import floor_contact, linalg, newton

FLOOR = 0.0


def floor_case(seed):
    rng = np.random.default_rng(seed)
    n_bodies, n = 2, 8
    body = rng.integers(0, n_bodies, size=n).astype(np.int32)
    local = rng.normal(scale=0.01, size=(n, 3))
    com = np.array([[0.0, 0.004, 0.0], [0.02, 0.006, 0.01]])
    rot = np.stack([exp_so3(rng.normal(scale=0.5, size=3)) for _ in range(n_bodies)])
    p = com[body] + np.einsum("nij,nj->ni", rot[body], local)
    start = p + rng.normal(scale=2e-4, size=(n, 3))  # some slips below eps, some beyond
    return {
        "body": body, "local": local, "k": rng.uniform(500, 2000, n), "mu": rng.uniform(0.2, 1.0, n),
        "lam": np.where(rng.random(n) < 0.7, rng.uniform(0.01, 0.1, n), 0.0), "start": start,
    }, com, rot  # fmt: skip


def evaluate(case, com, rot, eps=1e-4, project=False):
    dev = "cpu"
    n, nb = len(case["body"]), len(com)
    args = [
        wp.array(case["body"], dtype=int, device=dev),
        wp.array(case["local"], dtype=wp.vec3d, device=dev),
        wp.array(case["k"], dtype=wp.float64, device=dev),
        wp.array(case["mu"], dtype=wp.float64, device=dev),
        FLOOR,
        eps,
    ]
    data_in = [
        wp.array(case["lam"], dtype=wp.float64, device=dev),
        wp.array(case["start"], dtype=wp.vec3d, device=dev),
        wp.array(com, dtype=wp.vec3d, device=dev),
        wp.array(rot, dtype=wp.mat33d, device=dev),
    ]
    energy = wp.zeros(1, dtype=wp.float64, device=dev)
    active = wp.ones(1, dtype=int, device=dev)  # one world of the nb bodies
    wp.launch(floor_contact.floor_energy, n, [*args, nb, *data_in, active, energy], device=dev)
    grad = wp.zeros(2 * nb, dtype=wp.vec3d, device=dev)
    hess = wp.zeros(4 * n, dtype=wp.mat33d, device=dev)
    wp.launch(floor_contact.floor_gradient_hessian, n, [*args, 0, nb, *data_in, int(project), active, grad, hess], device=dev)
    H = np.zeros((6 * nb, 6 * nb))
    blocks = hess.numpy().reshape(n, 2, 2, 3, 3)
    for i, b in enumerate(case["body"]):
        for r in range(2):
            for c in range(2):
                H[3 * (2 * b + r) : 3 * (2 * b + r) + 3, 3 * (2 * b + c) : 3 * (2 * b + c) + 3] += blocks[i, r, c]
    return energy.numpy()[0], grad.numpy().ravel(), H


def moved(com, rot, delta):
    d = delta.reshape(-1, 2, 3)
    return com + d[:, 0], np.stack([exp_so3(d[b, 1]) @ rot[b] for b in range(len(rot))])


@pytest.mark.parametrize("seed", range(3))
def test_floor_contact_matches_finite_differences(seed):
    case, com, rot = floor_case(seed)
    _, grad, H = evaluate(case, com, rot)
    m, h = grad.size, 1e-7

    def chart_gradient(delta):
        g = evaluate(case, *moved(com, rot, delta))[1].reshape(-1, 2, 3)
        d = delta.reshape(-1, 2, 3)
        return np.concatenate([np.concatenate([g[b, 0], left_jacobian_so3(d[b, 1]).T @ g[b, 1]]) for b in range(len(com))])

    g_fd = np.array([(evaluate(case, *moved(com, rot, h * e))[0] - evaluate(case, *moved(com, rot, -h * e))[0]) / (2 * h) for e in np.eye(m)])
    np.testing.assert_allclose(grad, g_fd, atol=1e-6 * np.abs(g_fd).max())
    H_fd = np.stack([(chart_gradient(h * e) - chart_gradient(-h * e)) / (2 * h) for e in np.eye(m)], axis=1)
    np.testing.assert_allclose(H, H_fd, atol=1e-5 * np.abs(H).max())
    _, _, Hp = evaluate(case, com, rot, project=True)
    assert np.linalg.eigvalsh(Hp).min() > -1e-9 * np.abs(Hp).max()


def away(hand):
    q = hand.zero_pose()
    q[0:3] = [0.0, 0.4, 0.3]
    return q


def run_box(hand, frames, gravity=(0.0, -9.81, 0.0), friction=0.5, y0=0.005):
    box = sh.Box(half_extents=(0.005,) * 3, mass=0.005, position=(0.0, y0, 0.0), friction=friction)
    sim = sh.Simulator(hand, objects=[box], gravity=gravity)
    sim.reset(away(hand))
    path = []
    for _ in range(frames):
        sim.step()
        path.append((sim.object_transforms()[0, :3, 3].copy(), sim.stats["max_penetration"]))
    return sim, path


def test_box_on_the_floor_settles_and_stays(hand):
    sim, path = run_box(hand, 180, y0=0.006)  # dropped from 1 mm
    settled = np.array([p for p, _ in path[90:]])
    drift = np.linalg.norm(settled - settled[0], axis=1).max()
    assert drift < 1e-4, f"drift {drift * 1e3:.3f} mm"
    assert max(pen for _, pen in path[90:]) <= 5e-4
    assert sim.stats["contacts"] >= 4
    R = sim.object_transforms()[0, :3, :3]
    assert np.abs(R - np.eye(3)).max() < 1e-3, "it lands flat"


def test_only_skin_contacts_make_every_newton_iteration_rebuild_the_matrix(hand):
    """Reusing the matrix is for the hand's free motion (SolverSettings.hessian_period): a box resting
    on the floor away from a hand closing to a fist changes nothing (the hand reuses its matrix as it
    does alone); a hand touching an object runs plain Newton (kernels.newton.hessian_due)."""
    from softhand.study.bench import fist_pose

    def close_fist(sim):
        stats = []
        for f in range(12):
            sim.set_target(away(hand) + fist_pose(hand, f / 12.0))
            sim.step()
            stats.append(sim.stats)
        return stats

    alone = sh.Simulator(hand)
    alone.reset(away(hand))
    alone_stats = close_fist(alone)
    assert sum(s["newton_iterations"] - s["matrix_builds"] for s in alone_stats) >= 5
    box = sh.Box(half_extents=(0.005,) * 3, mass=0.005, position=(0.0, 0.005, 0.0))
    with_box = sh.Simulator(hand, objects=[box])
    with_box.reset(away(hand))
    stats = close_fist(with_box)
    assert all(s["contacts"] > 0 for s in stats), "the box rests on the floor"
    # The first frame after the reset counts as a contact frame (Simulator.assume_contact): plain Newton,
    # elastic blocks kept for 8 iterations instead of 2, so the next frame starts from another state within the tolerance.
    assert [s["newton_iterations"] for s in stats[1:]] == [s["newton_iterations"] for s in alone_stats[1:]]
    assert [s["matrix_builds"] for s in stats[2:]] == [s["matrix_builds"] for s in alone_stats[2:]]
    # After a near-converged full step, iteration 1 of 8 reuses the matrix unless the skin touches.
    for skin_contacts, due in ((0.0, 0), (3.0, 1)):  # one world: column 0 of ls and nt, row 0 of the stats
        ls = np.zeros((newton.N_LS_SCALARS, 1))
        ls[newton.ALPHA], ls[newton.RESIDUAL], ls[newton.TOL] = 1.0, 2e-4, 1e-4
        nt = np.zeros((newton.N_NEWTON_INTS, 1), dtype=np.int32)
        nt[newton.ACCEPTED], nt[newton.N_MAX], nt[newton.N_CONTINUE] = 1, 8, 1  # the world is in the Newton loop
        ls, nt = wp.array(ls, dtype=wp.float64, device="cpu"), wp.array(nt, dtype=int, device="cpu")
        contact_stats = wp.array([[0.0, 25.0, 0.1, skin_contacts]], dtype=wp.float64, device="cpu")
        loop = np.zeros(newton.N_LOOP_COUNTS, dtype=np.int32)
        loop[newton.LOOP_NEWTON] = 1
        loop = wp.array(loop, dtype=int, device="cpu")
        history = wp.zeros((9, 1), dtype=wp.float64, device="cpu")
        cg_counters = wp.array(np.full((linalg.N_CG_INTS, 1), 30, dtype=np.int32), dtype=int, device="cpu")
        wp.launch(newton.newton_decide, 1, [ls, nt, history, contact_stats, 8, 30, cg_counters, loop], device="cpu")
        assert nt.numpy()[newton.HESSIAN_DUE, 0] == due
        assert loop.numpy()[newton.LOOP_MATRIX] == due, "a world that rebuilds its matrix is counted"


@pytest.mark.parametrize(
    "age, residual, skin_contacts, matrix, elastic",
    [
        (0, 2e-4, 0.0, 0, 0), (0, 5e-3, 0.0, 1, 1), (0, 2e-4, 3.0, 1, 0), (0, 5e-3, 3.0, 1, 0), (6, 5e-3, 3.0, 1, 0),
        (7, 5e-3, 3.0, 1, 1),
    ],  # fmt: skip
)
def test_a_rebuild_forced_by_skin_contacts_keeps_the_elastic_blocks(age, residual, skin_contacts, matrix, elastic):
    """The iteration after one whose elastic blocks were ``age`` iterations old (a period of 8):
    without contacts the skin's elastic blocks are rebuilt with the matrix (far from convergence) or
    kept with it (near); with the skin on an object every iteration rebuilds the matrix, but the
    elastic blocks only once they are 8 iterations old, counted across frames
    (``kernels.newton.elastic_due``)."""

    ls = np.zeros((newton.N_LS_SCALARS, 1))  # one world
    ls[newton.ALPHA], ls[newton.RESIDUAL], ls[newton.TOL] = 1.0, residual, 1e-4
    nt = np.zeros((newton.N_NEWTON_INTS, 1), dtype=np.int32)
    nt[newton.ACCEPTED], nt[newton.N_MAX], nt[newton.N_CONTINUE], nt[newton.N_ITER] = 1, 16, 1, 3
    nt[newton.ELASTIC_AGE] = age
    ls, nt = wp.array(ls, dtype=wp.float64, device="cpu"), wp.array(nt, dtype=int, device="cpu")
    contact_stats = wp.array([[0.0, 25.0, 0.1, skin_contacts]], dtype=wp.float64, device="cpu")
    loop = wp.array([1, 0, 0], dtype=int, device="cpu")  # the world is in the Newton loop
    cg_counters = wp.array(np.full((linalg.N_CG_INTS, 1), 30, dtype=np.int32), dtype=int, device="cpu")
    history = wp.zeros((17, 1), dtype=wp.float64, device="cpu")
    wp.launch(newton.newton_decide, 1, [ls, nt, history, contact_stats, 8, 30, cg_counters, loop], device="cpu")
    out = nt.numpy()[:, 0]
    assert out[newton.N_CONTINUE] == 1
    assert (out[newton.HESSIAN_DUE], out[newton.ELASTIC_DUE]) == (matrix, elastic)
    assert out[newton.ELASTIC_AGE] == (0 if elastic else age + 1)


@pytest.mark.parametrize("age, skin_contacts, elastic", [(3, 3.0, 0), (8, 3.0, 1), (1, 0.0, 0), (3, 0.0, 1), ("stale", 3.0, 1), ("stale", 0.0, 1)])
def test_a_frame_starts_with_the_last_frames_elastic_blocks_while_they_are_young(age, skin_contacts, elastic):
    """A frame's first iteration always builds the matrix; it keeps the elastic blocks of an earlier
    frame (the state's ``elastic_age``) that are under 8 iterations old with the skin on an object,
    under 2 with the skin free (after a frame of one iteration), and recomputes them when older or
    stale (a placed hand); its CG solves get ``max_cg_contact`` iterations instead of ``max_cg`` where
    the skin touched an object."""
    from softhand.kernels import newton

    ls = wp.zeros((newton.N_LS_SCALARS, 1), dtype=wp.float64, device="cpu")
    nt = np.zeros((newton.N_NEWTON_INTS, 1), dtype=np.int32)
    nt[newton.N_MAX] = 16
    nt = wp.array(nt, dtype=int, device="cpu")
    contact_stats = wp.array([[0.0, 25.0, 0.1, skin_contacts]], dtype=wp.float64, device="cpu")
    age_in = wp.array([newton.ELASTIC_STALE if age == "stale" else age], dtype=int, device="cpu")
    history = wp.zeros((17, 1), dtype=wp.float64, device="cpu")
    loop = wp.zeros(newton.N_LOOP_COUNTS, dtype=int, device="cpu")
    cg_counters = wp.zeros((linalg.N_CG_INTS, 1), dtype=int, device="cpu")
    wp.launch(newton.newton_begin, 1, [ls, nt, history, contact_stats, age_in, 8, 30, 15, cg_counters, loop], device="cpu")
    out = nt.numpy()[:, 0]
    assert (out[newton.HESSIAN_DUE], out[newton.ELASTIC_DUE]) == (1, elastic)
    assert out[newton.ELASTIC_AGE] == (0 if elastic else age)
    assert cg_counters.numpy()[linalg.CG_MAX, 0] == (15 if skin_contacts else 30), "contact frames get the smaller CG budget"


@pytest.mark.parametrize("degrees, slides", [(20.0, False), (25.0, False), (40.0, True)])
def test_tilted_gravity_sticks_or_slides_as_coulomb_says(hand, degrees, slides):
    """mu = 0.5 holds up to 26.6 deg. Sticking, the friction anchors hold the box in place for good
    (measured: no creep at 20 deg; at 25 deg 0.17 mm of elastic give in the first second, then none);
    sliding, it accelerates at g (sin - mu cos) (measured 2.548 against 2.548 m/s^2)."""
    mu, g, t = 0.5, 9.81, np.radians(degrees)
    gravity = (g * np.sin(t), -g * np.cos(t), 0.0)
    sim, path = run_box(hand, 180 if not slides else 90, gravity=gravity, friction=mu)
    x = np.array([p[0] for p, _ in path])
    dt = sim.dt
    if not slides:
        assert abs(x[89] - x[10]) < 3e-4, f"gave {abs(x[89] - x[10]) * 1e3:.3f} mm in 0.9 s"
        assert abs(x[179] - x[90]) < 1e-5, f"crept {abs(x[179] - x[90]) * 1e3:.4f} mm in the next second"
    else:
        v = np.gradient(x, dt)
        a = np.polyfit(np.arange(30, 90) * dt, v[30:90], 1)[0]
        expected = g * (np.sin(t) - mu * np.cos(t))
        assert a == pytest.approx(expected, rel=0.02)


def test_objects_validate_their_arguments():
    with pytest.raises(ValueError, match="half_extents"):
        sh.Box(half_extents=(0.01, -0.01, 0.01))
    with pytest.raises(ValueError, match="mass"):
        sh.Sphere(0.01, mass=0.0)
    with pytest.raises(ValueError, match="radius"):
        sh.Capsule(float("nan"), 0.02)
    with pytest.raises(ValueError, match="position"):
        sh.Box(position=(0.0, 1.0))
    with pytest.raises(FileNotFoundError, match="mesh"):
        sh.MeshObject("/no/such/mesh.stl")
    import trimesh

    broken = trimesh.creation.box(extents=(0.02, 0.02, 0.02))
    broken.vertices[0] = np.nan
    with pytest.raises(ValueError, match="mesh"):
        sh.MeshObject(mesh=broken)
    for bad in (True, "0.1", None):
        with pytest.raises(ValueError, match="mass"):
            sh.Box(mass=bad) if bad is not None else sh.Sphere(0.01, mass=[0.1])
    cube = sh.Box(position=(0.0, 0.005, 0.0))
    with pytest.raises(AttributeError):  # checked once, so fixed after
        cube.position = (0.0, np.nan, 0.0)
    with pytest.raises(ValueError, match="read-only"):
        cube.position[1] = np.nan
    hand = sh.load_hand(resolution="coarse")
    with pytest.raises(ValueError, match="objects"):
        sh.Simulator(hand, objects=["cube"])


def test_a_scene_that_starts_overlapped_warns_after_its_first_frame():
    hand = sh.load_hand(resolution="coarse")
    inside = sh.Simulator(hand, objects=[sh.Box(half_extents=(0.005,) * 3, mass=0.005, position=(0.0, 0.005, -0.12))])
    with pytest.warns(RuntimeWarning, match="started inside the hand, the floor"):
        inside.step()
    assert inside.stats["max_penetration"] > 2e-3
    clear = sh.Simulator(hand, objects=[sh.Box(half_extents=(0.005,) * 3, mass=0.005, position=(0.3, 0.005, 0.0))])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        inside.step()  # only the first frame is checked
        clear.step()
    assert clear.stats["max_penetration"] < 1e-3


def test_sphere_capsule_and_mesh_rest_on_the_floor():
    import trimesh

    hand = sh.load_hand(resolution="coarse")
    objects = [
        sh.Sphere(0.01, mass=0.004, position=(0.1, 0.012, 0.0)),
        sh.Capsule(0.008, 0.02, mass=0.006, position=(-0.1, 0.009, 0.0), rotation=(0.0, 0.0, np.pi / 2)),
        sh.MeshObject(trimesh.creation.icosphere(subdivisions=2, radius=0.01), mass=0.004, position=(0.0, 0.012, 0.1)),
    ]
    sim = sh.Simulator(hand, objects=objects)
    sim.reset(away(hand))
    for _ in range(120):
        sim.step()
    T = sim.object_transforms()
    np.testing.assert_allclose(T[0, 1, 3], 0.01, atol=6e-4)
    np.testing.assert_allclose(T[1, 1, 3], 0.008, atol=6e-4)
    np.testing.assert_allclose(T[2, 1, 3], 0.01, atol=6e-4)
    assert sim.stats["max_penetration"] <= 5e-4


def contact_case(seed):
    """Three skin nodes near a box and a sphere: some inside (normal force), some with lagged friction."""
    from softhand.kernels import object_contact

    rng = np.random.default_rng(seed)
    com = np.array([[0.0, 0.0, 0.0], [0.03, 0.0, 0.0]])
    rot = np.stack([exp_so3(rng.normal(scale=0.4, size=3)) for _ in range(2)])
    x = np.concatenate([com[0] + rng.uniform(-0.006, 0.006, (3, 3)), com[1] + rng.normal(scale=0.006, size=(3, 3))])
    n_skin, n_obj = len(x), 2
    lam = np.where(rng.random((n_skin, n_obj)) < 0.7, rng.uniform(0.01, 0.1, (n_skin, n_obj)), 0.0)
    normal = rng.normal(size=(n_skin, n_obj, 3))
    normal /= np.linalg.norm(normal, axis=2, keepdims=True)
    material = np.einsum("oji,soj->soi", rot, x[:, None, :] - com[None]) + rng.normal(scale=3e-6, size=(n_skin, n_obj, 3))
    arrays = dict(
        skin=np.arange(n_skin, dtype=np.int32), body=np.array([0, 1], dtype=np.int32),
        kind=np.array([object_contact.BOX, object_contact.SPHERE], dtype=np.int32),
        size=np.array([[0.005, 0.004, 0.006], [0.008, 0.0, 0.0]]), offset=np.zeros((2, 3)),
        friction=np.array([0.5, 0.9]), lam=lam, normal=normal, material=material,
    )  # fmt: skip
    return arrays, x, com, rot


def contact_terms(c, x, com, rot, eps=1e-5, k=2000.0):
    from softhand.kernels import object_contact

    dev = "cpu"
    args = [
        wp.array(c["skin"], dtype=int, device=dev), wp.array(c["body"], dtype=int, device=dev),
        wp.array(c["kind"], dtype=int, device=dev), wp.array(c["size"], dtype=wp.vec3d, device=dev),
        wp.zeros(len(c["kind"]), dtype=wp.uint64, device=dev),
        wp.array(c["offset"], dtype=wp.vec3d, device=dev), wp.array(c["friction"], dtype=wp.float64, device=dev),
        k, eps, wp.array(c["lam"], dtype=wp.float64, device=dev), wp.array(c["normal"], dtype=wp.vec3d, device=dev),
        wp.array(c["material"], dtype=wp.vec3d, device=dev), wp.array(x, dtype=wp.vec3d, device=dev),
        wp.array(com, dtype=wp.vec3d, device=dev), wp.array(rot, dtype=wp.mat33d, device=dev),
    ]  # fmt: skip
    energy = wp.zeros(1, dtype=wp.float64, device=dev)
    shape = (len(x), len(com))
    n_nodes = len(x)
    worlds = [n_nodes, len(com)]  # one world: every node, every object
    active = wp.ones(1, dtype=int, device=dev)
    wp.launch(object_contact.contact_energy, shape, [*args[:9], *worlds, *args[9:], active, energy], device=dev)
    grad = wp.zeros(n_nodes + 2 * len(com), dtype=wp.vec3d, device=dev)
    hess = wp.zeros(len(x) * len(com) * 9, dtype=wp.mat33d, device=dev)
    wp.launch(object_contact.contact_gradient_hessian, shape, [*args[:9], n_nodes, *worlds, *args[9:], active, grad, hess], device=dev)
    return energy.numpy()[0], grad.numpy().ravel(), hess.numpy()


def test_skin_object_contact_gradient_matches_finite_differences():
    for seed in range(3):
        c, x, com, rot = contact_case(seed)
        energy, grad, hess = contact_terms(c, x, com, rot)
        assert energy > 0.0
        n = len(x)

        def energy_at(delta):
            d = delta.reshape(-1, 3)
            xs = x + d[:n]
            coms = com + d[n::2]
            rots = np.stack([exp_so3(d[n + 2 * b + 1]) @ rot[b] for b in range(len(com))])
            return contact_terms(c, xs, coms, rots)[0]

        h = 1e-8
        g_fd = np.array([(energy_at(h * e) - energy_at(-h * e)) / (2 * h) for e in np.eye(grad.size)])
        np.testing.assert_allclose(grad, g_fd, atol=2e-6 * np.abs(g_fd).max())
        # Each pair's Gauss-Newton Hessian (9 blocks over node, translation, rotation) is PSD.
        for b in hess.reshape(-1, 3, 3, 3, 3):
            H = b.transpose(0, 2, 1, 3).reshape(9, 9)
            assert np.linalg.eigvalsh(0.5 * (H + H.T)).min() > -1e-9 * max(1.0, np.abs(H).max())


def frictionless_single_object(c, com, rot, o):
    """The contact case restricted to object ``o``, without friction."""
    one = {k: v[o : o + 1] for k, v in c.items() if k in ("kind", "size", "offset", "friction")}
    one.update(skin=c["skin"], body=np.array([0], dtype=np.int32), lam=np.zeros_like(c["lam"][:, o : o + 1]))
    one.update(normal=c["normal"][:, o : o + 1], material=c["material"][:, o : o + 1])
    return one, com[o : o + 1], rot[o : o + 1]


def test_skin_object_contact_hessian_is_exact_on_flat_faces_and_gauss_newton_on_spheres():
    """Without friction, a node inside a box has a linear signed distance, so the Gauss–Newton blocks
    over (node, object translation) are the exact Hessian: they match central differences of the
    gradient. Inside a sphere they are k n n^T, the curvature term k d (I - n n^T) / |x - c| dropped."""
    k, h = 2000.0, 1e-7
    for seed in range(3):
        c, x, com, rot = contact_case(seed)
        n = len(x)
        box, box_com, box_rot = frictionless_single_object(c, com, rot, 0)
        _, _, hess = contact_terms(box, x, box_com, box_rot, k=k)
        hess = hess.reshape(n, 3, 3, 3, 3)  # pair (node i), block row, block column, 3x3
        assert np.abs(hess[:, 0, 0]).max() > 0.5 * k  # some nodes are inside the box
        for i in range(n):
            for j in range(3):
                xp, xm = x.copy(), x.copy()
                xp[i, j] += h
                xm[i, j] -= h
                column = (contact_terms(box, xp, box_com, box_rot, k=k)[1] - contact_terms(box, xm, box_com, box_rot, k=k)[1]) / (2 * h)
                column = column.reshape(-1, 3)
                np.testing.assert_allclose(column[i], hess[i, 0, 0][:, j], atol=1e-8 * k)  # node, node
                np.testing.assert_allclose(column[n], hess[i, 1, 0][:, j], atol=1e-8 * k)  # translation, node
        ball, ball_com, ball_rot = frictionless_single_object(c, com, rot, 1)
        _, _, hess = contact_terms(ball, x, ball_com, ball_rot, k=k)
        hess = hess.reshape(n, 3, 3, 3, 3)
        offset = x - ball_com[0]
        distance = np.linalg.norm(offset, axis=1)
        inside = distance < c["size"][1, 0]
        assert inside.any() and not inside.all()
        for i in range(n):
            expected = k * np.outer(offset[i], offset[i]) / distance[i] ** 2 if inside[i] else np.zeros((3, 3))
            np.testing.assert_allclose(hess[i, 0, 0], expected, atol=1e-9 * k)


def test_a_ball_dropped_on_the_upturned_palm_stays_on_it(hand):
    q = hand.zero_pose()
    q[0:3] = [0.0, 0.1, 0.0]
    q[3:6] = [0.0, 0.0, np.pi]  # palm up
    x = hand.rest_vertices @ exp_so3(q[3:6]).T + q[:3]
    rest = hand.rest_vertices
    palm = (rest[:, 0] > -0.01) & (rest[:, 0] < 0.03) & (rest[:, 2] > -0.08) & (rest[:, 2] < -0.04)
    top = x[palm, 1].max()
    ball = sh.Sphere(0.012, mass=0.01, position=(x[palm, 0].mean(), top + 0.015, x[palm, 2].mean()), friction=0.8)
    sim = sh.Simulator(hand, objects=[ball])
    sim.reset(q)
    heights, penetration = [], []
    for _ in range(90):
        sim.step()
        heights.append(sim.object_transforms()[0, 1, 3])
        penetration.append(sim.stats["max_penetration"])
    assert min(heights) > top, "the ball never passes through the hand"
    # It comes to rest on the palm: settled, and no higher than resting on the palm's highest point.
    assert np.ptp(heights[-30:]) < 1e-3
    assert top < heights[-1] < top + 0.012 + 1e-3
    assert max(penetration[30:]) < 5e-4


def test_bones_objects_and_recording_with_objects(hand, tmp_path):
    from pxr import Usd, UsdGeom

    objects = [sh.Box(half_extents=(0.01, 0.005, 0.02), mass=0.01, position=(0.0, 0.005, 0.0), rotation=(0.0, 0.4, 0.0)),
               sh.Sphere(0.01, mass=0.004, position=(0.1, 0.01, 0.0)), sh.Capsule(0.008, 0.02, position=(-0.1, 0.008, 0.0), rotation=(0.0, 0.0, np.pi / 2))]  # fmt: skip
    sim = sh.Simulator(hand, objects=objects)
    sim.reset(away(hand))
    np.testing.assert_allclose(sim.bone_transforms(), hand.bone_transforms(away(hand)), atol=1e-12)
    T0 = sim.object_transforms()
    assert T0.shape == (3, 4, 4)
    np.testing.assert_allclose(T0[0, :3, :3], exp_so3(np.array([0.0, 0.4, 0.0])), atol=1e-12)
    np.testing.assert_allclose(T0[:, :3, 3], [o.position for o in objects], atol=1e-12)
    path = tmp_path / "objects.usda"
    with sh.UsdRecorder(path, sim) as rec:
        for _ in range(3):
            sim.step()
            rec.record()
    stage = Usd.Stage.Open(str(path))
    for k, T in enumerate(sim.object_transforms()):
        xf = UsdGeom.Xformable(stage.GetPrimAtPath(f"/World/Objects/object{k}"))
        np.testing.assert_allclose(np.array(xf.ComputeLocalToWorldTransform(3.0)).T, T, atol=1e-9)
    assert stage.GetPrimAtPath("/World/Objects/object0/Shape").IsA(UsdGeom.Cube)
    assert stage.GetPrimAtPath("/World/Objects/object1/Shape").IsA(UsdGeom.Sphere)
    assert stage.GetPrimAtPath("/World/Objects/object2/Shape").IsA(UsdGeom.Capsule)
    from pxr import UsdValidation

    context = UsdValidation.ValidationContext(UsdValidation.ValidationRegistry().GetOrLoadAllValidators())
    errors = [e for e in context.Validate(stage) if e.GetType() == UsdValidation.ValidationErrorType.Error]
    assert not errors, [e.GetMessage() for e in errors]


def test_a_mesh_object_has_the_signed_distance_and_normal_of_its_shape():
    """A box-shaped MeshObject's distance queries (wp.Mesh, float32) match the analytic box."""
    import trimesh

    from softhand.kernels import object_contact

    @wp.kernel
    def distances(kind: int, size: wp.vec3d, mesh: wp.uint64, p: wp.array(dtype=wp.vec3d), d: wp.array(dtype=wp.float64), n: wp.array(dtype=wp.vec3d)):
        i = wp.tid()
        d[i] = object_contact.shape_sdf(kind, size, mesh, p[i])
        n[i] = object_contact.shape_normal(kind, size, mesh, p[i])

    half = np.array([0.005, 0.008, 0.012])
    box_mesh = sh.MeshObject(mesh=trimesh.creation.box(extents=2.0 * half), mass=0.01)
    vertices, faces = box_mesh.contact_mesh()
    mesh = wp.Mesh(points=wp.array(vertices, dtype=wp.vec3), indices=wp.array(faces.ravel(), dtype=int))
    rng = np.random.default_rng(1)
    points = rng.uniform(-1.6, 1.6, size=(200, 3)) * half
    results = {}
    for kind, mesh_id in ((object_contact.BOX, 0), (object_contact.MESH, mesh.id)):
        d = wp.zeros(len(points), dtype=wp.float64)
        n = wp.zeros(len(points), dtype=wp.vec3d)
        wp.launch(distances, len(points), [kind, wp.vec3d(*half), wp.uint64(mesh_id), wp.array(points, dtype=wp.vec3d), d, n])
        results[kind] = d.numpy(), n.numpy()
    (d_box, n_box), (d_mesh, n_mesh) = results[object_contact.BOX], results[object_contact.MESH]
    assert np.any(d_box < 0) and np.any(d_box > 0)
    np.testing.assert_allclose(d_mesh, d_box, atol=1e-8)
    clear = np.abs(np.sort(np.abs(points) / half, axis=1)[:, -1] - np.sort(np.abs(points) / half, axis=1)[:, -2]) > 0.02
    np.testing.assert_allclose(n_mesh[clear], n_box[clear], atol=1e-4)  # away from the medial ridges inside


def test_the_skin_presses_on_a_mesh_object_between_its_vertices(hand):
    """The hand pressed onto a broad mesh plate under its palm, whose only vertices are its 8 corners:
    only the skin nodes' distance queries against the mesh can hold the skin out of it. The hand starts
    clear of the plate (its lowest skin over it, at the thumb's base, 2 mm above)."""
    import trimesh

    half = np.array([0.05, 0.005, 0.06])
    rest = hand.rest_vertices
    palm = (rest[:, 0] > -0.03) & (rest[:, 0] < 0.03) & (rest[:, 2] > -0.09) & (rest[:, 2] < -0.03)
    centre = np.array([rest[palm, 0].mean(), half[1], rest[palm, 2].mean()])
    plate = sh.MeshObject(mesh=trimesh.creation.box(extents=2.0 * half), mass=0.05, position=centre)
    assert len(plate.surface_samples()) == 8
    sim = sh.Simulator(hand, objects=[plate])
    q = hand.zero_pose()
    over = (np.abs(rest[:, 0] - centre[0]) < half[0]) & (np.abs(rest[:, 2] - centre[2]) < half[2])
    q[1] = 2.0 * half[1] + 0.002 - rest[over, 1].min()  # the skin over the plate 2 mm above it
    sim.reset(q)
    pressed = q.copy()
    pressed[1] -= 0.010  # the target pushes the hand 8 mm into the plate
    sim.set_target(pressed)
    for _ in range(45):
        sim.step()
    assert sim.stats["contacts"] > 8  # skin nodes, not only the plate's corners on the floor
    assert sim.stats["max_penetration"] < 2.5e-3  # of the 8 mm the target asks for (measured 0.9 mm)
    plate_pose = sim.object_transforms()[0]
    local = (sim.vertices() - plate_pose[:3, 3]) @ plate_pose[:3, :3]
    inner = (np.abs(local[:, 0]) < half[0] - 0.005) & (np.abs(local[:, 2]) < half[2] - 0.005)  # 5 mm in from the sides
    assert inner.sum() > 100 and local[inner, 1].min() > half[1] - 2.5e-3
    assert sim.object_transforms()[0, 1, 3] > half[1] - 1.5e-3  # pressed into the floor, the penalty's way
