"""Grasping with the hand: pad-pinch poses, and a 1 cm cube pinched, lifted, held and dropped."""

import numpy as np
import pytest

import softhand as sh
from softhand.hand.tetmesh import winding_numbers
from softhand.study.pinch import FACE_MARGIN, curled_start, pads, pinch_pose, plan_pinch_lift, plan_tip_pinch_lift, run_pinch_lift

CUBE_HALF = 0.005
CUBE_CENTRE = np.array([0.0, CUBE_HALF, -0.12])


def held_frames(plan, result) -> list[dict]:
    """The stats of the frames of the hold, from 0.1 s after the lift stops until the fingers open."""
    return [s for t, s in zip(result.times, result.frame_stats) if plan.hold_at + 0.1 <= t <= plan.open_at]


def test_pinch_pose_puts_the_pads_across_the_centre(hand):
    centre = np.array([0.02, 0.05, -0.1])
    q, axis = pinch_pose(hand, curled_start(hand), centre, 0.012)
    p, n = pads(hand, q)
    assert abs(axis[1]) < 1e-12 and abs(np.linalg.norm(axis) - 1.0) < 1e-12
    assert np.allclose(p.mean(axis=0), centre, atol=1e-9)
    assert abs((p[1] - p[0]) @ axis - 0.012) < 5e-4
    assert n[0] @ axis > 0.5 and n[1] @ axis < -0.5  # the pads face each other across the gap
    lo, hi = hand.dof_limits[6:].T
    assert np.all((q[6:] >= lo) & (q[6:] <= hi))


def test_pinch_plan_rejects_bad_sizes(hand):
    with pytest.raises(ValueError, match="half_width"):
        plan_pinch_lift(hand, CUBE_CENTRE, -0.005)
    with pytest.raises(ValueError, match="squeeze"):
        plan_pinch_lift(hand, CUBE_CENTRE, 0.005, squeeze=0.006)
    with pytest.raises(ValueError, match="turn_hand"):
        pinch_pose(hand, curled_start(hand), CUBE_CENTRE, 0.006, turn_hand="yes")


def pinched_objects():
    import trimesh

    cube = trimesh.creation.box(extents=(2.0 * CUBE_HALF,) * 3)
    return {
        "box": lambda yaw: sh.Box(half_extents=(CUBE_HALF,) * 3, mass=0.005, position=CUBE_CENTRE, rotation=(0.0, yaw, 0.0)),
        "sphere": lambda yaw: sh.Sphere(radius=CUBE_HALF + 0.001, mass=0.005, position=CUBE_CENTRE + [0.0, 0.001, 0.0]),
        "mesh": lambda yaw: sh.MeshObject(mesh=cube, mass=0.005, position=CUBE_CENTRE, rotation=(0.0, yaw, 0.0)),
    }


@pytest.fixture(scope="module")
def pinch_plan(hand):
    return plan_pinch_lift(hand, CUBE_CENTRE, CUBE_HALF)


@pytest.mark.parametrize("kind", ["box", "sphere", "mesh"])
def test_a_pinched_1cm_object_is_lifted_held_without_slip_and_dropped(hand, pinch_plan, kind, device):
    """The grasping issue's acceptance case (a 1 cm, 5 g cube lifted 5 cm, held 1 s with slip < 1 mm,
    released onto the floor), and the same for a 12 mm ball and a cube given as a mesh."""
    plan = pinch_plan
    body = pinched_objects()[kind](plan.box_yaw)
    rest_height = body.position[1]
    sim = sh.Simulator(hand, objects=[body], device=device)
    result = run_pinch_lift(sim, plan)
    assert result.lift > 0.048
    assert result.hold_slip < 1e-3
    held = held_frames(plan, result)
    assert max(s["max_penetration"] for s in held) <= 5e-4
    assert min(s["normal_force"] for s in held) > 2.0 * 0.005 * 9.81 / sim.friction  # a real grip, not luck
    assert abs(result.final_height - rest_height) < 5e-4  # back on the floor once the fingers open
    assert all(s["inverted_tets"] == 0 for s in result.frame_stats)
    assert max(s["max_penetration"] for s in result.frame_stats) <= 1e-3  # measured 0.14-0.23 mm (0.22-0.43 at 4000 N/m)
    assert sum(not s["converged"] for s in result.frame_stats) <= 0.01 * len(result.frame_stats)  # measured 0


def test_a_6cm_cube_is_grasped_by_the_whole_hand_and_lifted(hand):
    """Thumb against index, middle and ring on the far face; the fingers reach around the box, not
    through it (the pose fit keeps the other bones out)."""
    half = 0.03
    centre = np.array([0.0, half, -0.12])
    plan = plan_pinch_lift(hand, centre, half, squeeze=0.004, fingers=("index", "middle", "ring"))
    cube = sh.Box(half_extents=(half,) * 3, mass=0.05, position=centre, rotation=(0.0, plan.box_yaw, 0.0))
    result = run_pinch_lift(sh.Simulator(hand, objects=[cube]), plan)
    assert result.lift > 0.045
    assert result.hold_slip < 1e-3
    assert abs(result.final_height - half) < 5e-4
    held = held_frames(plan, result)
    assert max(s["max_penetration"] for s in held) <= 5e-4  # measured 0.30 mm
    assert max(s["max_penetration"] for s in result.frame_stats) <= 1e-3  # measured 0.33 mm (1.5 mm before the sliding anchors)
    assert all(s["inverted_tets"] == 0 for s in result.frame_stats)
    assert sum(not s["converged"] for s in result.frame_stats) <= 0.01 * len(result.frame_stats)  # measured 0


def test_two_fingers_pads_stay_on_a_3cm_cubes_face(hand):
    """Index and middle against the thumb on a 3 cm cube: the free fit spread their pads 20 mm either
    side of the centre, past the face's 15 mm edges; they are kept near FACE_MARGIN inside them
    (measured 10.9 mm from the centre at most against 10.0: the grasp's opposition and clearance
    weights pull them a little further out)."""
    half = 0.015
    centre = np.array([0.0, half, -0.12])
    for squeeze in (0.004, 0.008):
        plan = plan_pinch_lift(hand, centre, half, squeeze=squeeze, fingers=("index", "middle"))
        p, _ = pads(hand, plan.pinched, ("thumb", "index", "middle"))
        up = np.array([0.0, 1.0, 0.0])
        along = np.stack([np.cross(plan.axis, up), up], axis=1)
        on_face = (p - centre) @ along
        assert np.abs(on_face[1:]).max() < half - FACE_MARGIN + 1.5e-3, on_face * 1e3


def test_a_grasp_plan_puts_every_pad_at_the_squeeze_depth(hand):
    """Each pad's depth weighs DEPTH_WEIGHT in the fit: on a 3 cm cube every pad of a grasp has its
    target the squeeze inside its face (measured within 0.59 mm, traded for the thumb's opposition; at
    weight 1 the middle's stayed 3-5 mm short)."""
    half = 0.015
    centre = np.array([0.0, half, -0.12])
    squeeze = 0.004
    plan = plan_pinch_lift(hand, centre, half, squeeze=squeeze, fingers=("index", "middle"))
    p, _ = pads(hand, plan.pinched, ("thumb", "index", "middle"))
    depth = np.r_[(p[0] - centre) @ plan.axis + half, half - (p[1:] - centre) @ plan.axis]
    assert np.abs(depth - squeeze).max() < 8e-4, depth * 1e3


@pytest.mark.slow
@pytest.mark.parametrize("squeeze", [0.004, 0.008])
def test_a_grasp_of_a_3cm_300g_cube_is_stronger_than_a_pinch_at_the_same_squeeze(hand, squeeze):
    """Thumb against index and middle, and thumb against index (measured at 4 / 8 mm: grasp 16.5 /
    37.8 N, lift 47.4 / 47.3 mm, slip 0.08 / 0.02 mm; pinch 11.5 / 25.4 N, 45.5 / 50.6 mm: two fingers'
    springs in parallel against the thumb's). At 4 mm the grasp meets #15's bounds: 0.32 mm deep in
    the hold, 0.76 mm at most."""
    half = 0.015
    centre = np.array([0.0, half, -0.12])
    grip, weakest = {}, {}
    for name, fingers in (("pinch", ("index",)), ("grasp", ("index", "middle"))):
        plan = plan_pinch_lift(hand, centre, half, squeeze=squeeze, fingers=fingers)
        cube = sh.Box(half_extents=(half,) * 3, mass=0.3, position=centre, rotation=(0.0, plan.box_yaw, 0.0))
        sim = sh.Simulator(hand, objects=[cube])
        result = run_pinch_lift(sim, plan)
        assert result.lift > (0.046 if name == "grasp" else 0.04), name
        assert result.hold_slip < 1e-3, name
        assert all(s["inverted_tets"] == 0 for s in result.frame_stats), name
        assert sum(not s["converged"] for s in result.frame_stats) <= 0.01 * len(result.frame_stats), name
        held = held_frames(plan, result)
        grip[name], weakest[name] = np.mean([s["normal_force"] for s in held]), min(s["normal_force"] for s in held)
        if name == "grasp" and squeeze == 0.004:
            assert max(s["max_penetration"] for s in held) <= 5e-4
            assert max(s["max_penetration"] for s in result.frame_stats) <= 1e-3
    assert grip["grasp"] > 1.2 * grip["pinch"], grip
    assert min(weakest.values()) > 2.0 * 0.3 * 9.81 / sim.friction, weakest  # real grips, twice what holds it


def test_a_tip_pinch_lifts_a_1cm_cube_holds_it_and_releases_it(hand):
    """The finger ends pressed 2 mm into opposite faces, the grip axis level (measured: lift 50.2 mm,
    slip 0.00 mm, grip 11.1 N, 0.20 mm deep in the hold and 0.27 mm at most, every frame converged;
    the code before the sliding anchors lifted it too, 0.06 mm of slip, 32 of 297 frames unconverged)."""
    plan = plan_tip_pinch_lift(hand, CUBE_CENTRE, CUBE_HALF, squeeze=0.002)
    tips = hand.fingertips(plan.pinched)[:2]
    assert abs((tips[1] - tips[0]) @ plan.axis - 2.0 * (CUBE_HALF - 0.002)) < 1e-4
    assert np.linalg.norm(tips.mean(axis=0) - CUBE_CENTRE) < 1e-9
    cube = sh.Box(half_extents=(CUBE_HALF,) * 3, mass=0.005, position=CUBE_CENTRE, rotation=(0.0, plan.box_yaw, 0.0))
    result = run_pinch_lift(sh.Simulator(hand, objects=[cube]), plan)
    assert result.lift > 0.048
    assert result.hold_slip < 1e-3
    held = held_frames(plan, result)
    assert max(s["max_penetration"] for s in held) <= 5e-4
    assert max(s["max_penetration"] for s in result.frame_stats) <= 1e-3
    assert abs(result.final_height - CUBE_HALF) < 5e-4
    assert sum(not s["converged"] for s in result.frame_stats) <= 0.01 * len(result.frame_stats)
    with pytest.raises(ValueError, match="squeeze"):
        plan_tip_pinch_lift(hand, CUBE_CENTRE, CUBE_HALF, squeeze=CUBE_HALF)


def test_a_tip_pinch_lifts_a_12mm_ball_holds_it_and_releases_it(hand):
    """The finger ends pressed 2 mm into a 12 mm, 5 g ball across its centre. Measured: lift 46.7 mm
    (the ball settles below the finger ends' line as they close, so it rises less than the hand's
    50 mm), slip 0.0002 mm, 3.0 N, 0.16 mm deep in the hold and 0.49 mm at worst, back on the floor
    0.09 mm below its start; every frame converged, the one where the ball leaves the floor in 45
    Newton iterations (with a budget of 16, 3 of 297 frames ended at it; the same in every run of
    benchmarks/robustness.py --scenes tip-sphere)."""
    radius = CUBE_HALF + 0.001
    centre = np.array([0.0, radius, CUBE_CENTRE[2]])
    plan = plan_tip_pinch_lift(hand, centre, radius, squeeze=0.002)
    ball = sh.Sphere(radius=radius, mass=0.005, position=centre)
    sim = sh.Simulator(hand, objects=[ball])
    result = run_pinch_lift(sim, plan)
    assert result.lift > 0.045
    assert result.hold_slip < 1e-3
    held = held_frames(plan, result)
    assert max(s["max_penetration"] for s in held) <= 5e-4
    assert min(s["normal_force"] for s in held) > 2.0 * 0.005 * 9.81 / sim.friction
    assert max(s["max_penetration"] for s in result.frame_stats) <= 1e-3
    assert abs(result.final_height - radius) < 5e-4
    assert all(s["inverted_tets"] == 0 for s in result.frame_stats)
    assert sum(not s["converged"] for s in result.frame_stats) <= 0.01 * len(result.frame_stats)


def test_a_pinched_cube_set_down_on_a_cube_stays_on_it(hand):
    """#15: a cube can be set down on another with the hand. The 1 cm cube pinched, lifted, carried
    over a 3 cm cube, lowered until the finger ends reach its top, let go, the hand raised: it rests
    on the big cube. Measured: on it to 0.011 mm, 0.38 mm deepest, every frame converged (lowered
    instead until the small cube met the top, the finger ends pressed 2.8 mm into it). With the
    contact CG budget one of benchmarks/robustness.py's seven runs (the cube moved 100 nm) has 5 of
    342 frames at the Newton budget, the others none: the bound leaves room for that."""
    from softhand.study.robustness import Variant, set_down_scene

    outcome = set_down_scene(hand, Variant())
    assert outcome.result == "stacked"
    assert outcome.lift_mm > 45.0
    assert outcome.max_penetration_mm <= 1.0
    assert outcome.unconverged <= 0.03 * outcome.frames


def test_the_step_bound_stops_a_fast_node_at_the_allowance():
    """A node flying at a box face: alpha lets it reach exactly ``allowance`` deep (convex bound). A
    node already inside may go ``allowance`` deeper than it is: one pressed to the allowance must not
    hold the step at ~0 (that froze a pinch)."""
    import warp as wp

    from softhand.kernels import object_contact

    dev = "cpu"
    half, allowance = 0.005, 0.002
    # 15 mm off the +z face flying at it; 25 mm above, falling onto the top; moving away; sliding over
    # it; inside, just short of the allowance deep, pressed 1 mm deeper; 1 mm deep, pushed 5 mm.
    x = np.array([[0.0, 0.0, 0.02], [0.0, 0.03, 0.0], [0.02, 0.0, 0.0], [0.0, 0.006, 0.0], [0.0, 0.0, half - allowance + 1e-9], [0.0, 0.0, half - 0.001]])
    step = np.array([[0.0, 0.0, -0.05], [0.0, -0.05, 0.0], [0.05, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.0, -0.001], [0.0, 0.0, -0.005], [0.0] * 3, [0.0] * 3])
    alpha = wp.array([1.0], dtype=wp.float64, device=dev)

    def run(nodes):
        alpha.fill_(1.0)
        wp.launch(
            object_contact.contact_step_bound,
            (len(nodes), 1),
            [
                wp.array(nodes, dtype=int, device=dev), wp.array([0], dtype=int, device=dev),
                wp.array([0], dtype=int, device=dev), wp.array([[half] * 3], dtype=wp.vec3d, device=dev),
                wp.zeros(1, dtype=wp.uint64, device=dev),
                wp.zeros(1, dtype=wp.vec3d, device=dev), wp.array([allowance], dtype=wp.float64, device=dev), 6, 6, 1,
                wp.array(x, dtype=wp.vec3d, device=dev), wp.zeros(1, dtype=wp.vec3d, device=dev),
                wp.array(np.eye(3)[None], dtype=wp.mat33d, device=dev), wp.array(step, dtype=wp.vec3d, device=dev),
                wp.ones(1, dtype=int, device=dev), alpha,
            ],  # fmt: skip
            device=dev,
        )
        return alpha.numpy()[0]

    assert run([0]) == pytest.approx((0.015 + allowance) / 0.05, rel=1e-9)
    assert run([2]) == 1.0  # moving away
    assert run([1]) == pytest.approx((0.025 + allowance) / 0.05, rel=1e-9)  # far, but the step is long
    assert run([3]) == 1.0  # tangential
    assert run([0, 1, 2, 3]) == pytest.approx((0.015 + allowance) / 0.05, rel=1e-9)  # the smallest bound
    assert run([4]) == 1.0  # 1 mm deeper is within the allowance of where it is
    assert run([5]) == pytest.approx(allowance / 0.005, rel=1e-9)


@pytest.mark.parametrize("offset", [0.0, 1e-9, 2e-3])
def test_a_2m_per_s_sweep_pushes_a_1cm_cube_instead_of_passing_through_it(hand, offset):
    """The hand, fingers down and palm first, sweeps at 2 m/s (22 mm per frame, twice the cube) over
    the floor where the cube stands; the cube's centre must never end up inside the hand. Violent
    frames end at the Newton budget, so the cube is moved sideways by 1 nm and 2 mm as well (without
    the bound on object samples, 1 nm and 2 mm each put the cube inside the hand)."""
    from softhand.hand.kinematics import exp_so3, log_so3

    turn = exp_so3(np.array([-np.pi / 2.0, 0.0, 0.0]))  # fingers point down, the palm faces +z
    rest = hand.rest_vertices @ turn.T
    q = hand.zero_pose()
    q[3:6] = log_so3(turn)
    q[0:3] = [0.0, 0.002 - rest[:, 1].min(), -0.05 - rest[:, 2].max()]
    middle_tip = hand.fingertips(q)[2]
    cube = sh.Box(half_extents=(CUBE_HALF,) * 3, mass=0.005, position=(middle_tip[0] + offset, CUBE_HALF, 0.0))
    sim = sh.Simulator(hand, objects=[cube])
    sim.reset(q)
    speed, travel = 2.0, 0.15
    z0 = q[2]
    inside = []
    for f in range(int((travel / speed + 0.1) / sim.dt)):
        target = q.copy()
        target[2] = z0 + speed * min(f * sim.dt, travel / speed)
        sim.set_target(target)
        sim.step()
        centre = sim.object_transforms()[0, :3, 3]
        inside.append(winding_numbers([centre], sim.vertices(), hand.surface_faces)[0])
        assert sim.stats["max_penetration"] < CUBE_HALF
    assert max(inside) < 0.5
    assert centre[2] > CUBE_HALF  # moved along with the hand, not left behind it
