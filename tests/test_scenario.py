"""The pick-and-drop scenario: the user's grip and trajectory (visual guidance through the scaled hand),
the tracker noise, the trial's bookkeeping of lifts, drops, slips and rest at B, and bad input."""

import numpy as np
import pytest

import softhand as sh
from softhand.hand.kinematics import axis_angle_matrix, exp_so3
from softhand.study.pinch import carried_pads
from softhand.study.scenario import (
    HOLDING_PHASES,
    PHASES,
    RELEASED_PHASES,
    PickAndDropTask,
    SyntheticUser,
    Timing,
    UserGrip,
    make_task,
    make_user,
    plan_attempt,
    reference_centre,
    tracked_frames,
    user_grip,
    virtual_grip,
)
from softhand.study.synthetic_hand import SyntheticHand
from softhand.study.trial import OUTCOMES, _AttemptReview, run_trial

EXACT = {"tracker_noise": 0.0, "frame_jitter": 0.0, "timing_variation": 0.0}
UP = np.array([0.0, 1.0, 0.0])


@pytest.fixture(scope="module")
def virtual(hand):
    """The simulated hand's pad pinch of each task's cube (a few seconds each)."""
    return {name: virtual_grip(hand, make_task(name), 0.0035) for name in ("fine", "gross")}


def grip_of(hand, user, virtual, task_name: str) -> UserGrip:
    return user_grip(hand, user, make_task(task_name), virtual[task_name])


def phase_start(plan, name: str) -> float:
    return float(plan.times[plan.phases.index(name)])


def first_plan(user, grip, task, seed=0):
    return plan_attempt(user, grip, task, task.cube_centre_start, np.eye(3), np.random.default_rng(seed))


def moved_tips(hand, q, task, plan, centre) -> np.ndarray:
    """The fingertips of the simulated pose q (planned at the reference cube) turned by the plan's yaw
    and moved to the cube centred at ``centre``."""
    turn = axis_angle_matrix(UP, plan.yaw)
    return (hand.fingertips(q)[:2] - reference_centre(task)) @ turn.T + centre


@pytest.mark.parametrize("task_name", ["fine", "gross"])
@pytest.mark.parametrize("length", [0.159, 0.205])
def test_trajectory_overlays_the_virtual_grip(hand, virtual, task_name, length):
    """The user's scaled fingertips go where the virtual hand's are when its pads grip the cube."""
    user, task = make_user(length, **EXACT), make_task(task_name)
    grip = grip_of(hand, user, virtual, task_name)
    plan = first_plan(user, grip, task)
    assert plan.phases == PHASES
    centre = task.cube_centre_start
    # The grip turns onto a pair of the axis-aligned cube's faces.
    axis = axis_angle_matrix(UP, plan.yaw) @ grip.virtual.axis
    assert np.max(np.abs(axis)) == pytest.approx(1.0, abs=1e-9) and abs(plan.yaw) <= np.pi / 4 + 1e-9
    closed = plan.virtual_tips(phase_start(plan, "lift"))
    np.testing.assert_allclose(closed, moved_tips(hand, grip.virtual.pinched, task, plan, centre), atol=0.2e-3)
    opened = plan.virtual_tips(phase_start(plan, "close"))
    np.testing.assert_allclose(opened, moved_tips(hand, grip.virtual.opened, task, plan, centre), atol=0.2e-3)
    # The user's own thumb-index gap is about 1/s of the virtual one (their hand is smaller).
    own = user.hand.tracked(plan.pose(phase_start(plan, "lift"))).fingertips[:2]
    ratio = np.linalg.norm(own[1] - own[0]) / np.linalg.norm(closed[1] - closed[0])
    assert ratio == pytest.approx(1.0 / grip.scale, abs=0.02)
    # Hovering above the cube first; letting go above B at the drop height; ending above B.
    half = 0.5 * task.cube_size
    np.testing.assert_allclose(plan.centre_at(0.0)[0], centre + [0, half + task.approach_height, 0], atol=1e-12)
    release, closure = plan.centre_at(phase_start(plan, "release"))
    np.testing.assert_allclose(release, task.floor_point(task.goal, half + task.drop_height), atol=1e-12)
    assert closure == 1.0 and plan.centre_at(plan.duration)[1] == 0.0
    # Holding phases keep the grip closed and carry it rigidly.
    for t in np.linspace(phase_start(plan, "lift"), phase_start(plan, "release"), 5):
        tips = plan.virtual_tips(t)
        np.testing.assert_allclose(tips - plan.centre_at(t)[0], closed - centre, atol=1e-9)


@pytest.mark.parametrize("task_name", ["fine", "gross"])
@pytest.mark.parametrize("length", [0.159, 0.182, 0.205])
def test_retargeted_grip_lands_on_the_cube(hand, virtual, task_name, length):
    """"ours" puts the simulated fingertips where the user aims them (their scaled tips), so the pads
    close around the cube; "naive" puts them elsewhere."""
    user, task = make_user(length, **EXACT), make_task(task_name)
    grip = grip_of(hand, user, virtual, task_name)
    plan = first_plan(user, grip, task)
    errors = {}
    for strategy in ("ours", "naive"):
        rt = sh.Retargeter(hand, strategy)
        rt.calibrate(user.hand.tracked(user.hand.open_pose()))
        for t in np.arange(0.0, phase_start(plan, "lift") + 1e-9, 1.0 / 90.0):  # a warm-started sequence
            q = rt.retarget(user.hand.tracked(plan.pose(t)))
        errors[strategy] = np.abs(hand.fingertips(q)[:2] - plan.virtual_tips(t)).max()
        if strategy == "ours":
            pads, _ = carried_pads(hand, hand.bone_transforms(q))
            assert np.linalg.norm(pads.mean(axis=0) - task.cube_centre_start) < 0.5 * task.cube_size
    # Measured 0.5-1.1 mm (the fit also keeps the root on the user's palm and the joints near the
    # user's angles); naive > 2 mm.
    assert errors["ours"] < 1.5e-3
    assert errors["naive"] > 2e-3


def test_tracker_noise_and_jitter_are_reproducible_with_a_seed(hand, virtual):
    user, task = make_user(0.18, tracker_noise=0.0003, frame_jitter=0.003), make_task("fine")
    exact = make_user(0.18, **EXACT)
    plan = first_plan(exact, grip_of(hand, exact, virtual, "fine"), task)
    dt = 1.0 / 90.0

    def joints(who, seed):
        times, frames = tracked_frames(who, plan, dt, np.random.default_rng(seed))
        return times, np.array([f.joints for f in frames])

    times, a = joints(user, 3)
    _, b = joints(user, 3)
    _, c = joints(user, 4)
    _, clean = joints(exact, 3)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    assert len(times) == int(np.ceil(plan.duration / dt)) and times[1] - times[0] == pytest.approx(dt)
    # Mostly tracker noise (0.3 mm per coordinate), plus the motion over a few ms of sampling jitter.
    assert 0.2e-3 < np.median(np.abs(a - clean)) / 0.6745 < 0.6e-3


def test_timing_varies_within_its_bounds_and_plans_are_seeded(hand, virtual):
    task = make_task("gross")
    user, exact = make_user(0.17), make_user(0.17, **EXACT)
    grip = grip_of(hand, exact, virtual, "gross")
    nominal = first_plan(exact, grip, task).times
    plans = [first_plan(user, grip, task, seed) for seed in (1, 1, 2)]
    np.testing.assert_array_equal(plans[0].times, plans[1].times)
    assert not np.allclose(plans[0].times, plans[2].times)
    ratio = np.diff(plans[2].times) / np.diff(nominal)
    assert np.all(np.abs(ratio - 1.0) <= user.timing_variation + 1e-12)


def test_a_retry_starts_where_the_last_attempt_ended_and_grips_a_turned_cube(hand, virtual):
    user, task = make_user(0.19, **EXACT), make_task("fine")
    grip = grip_of(hand, user, virtual, "fine")
    turn = exp_so3(np.array([0.0, 0.4, 0.0]))
    lying = np.array([0.02, 0.005, 0.03])
    start = np.array([0.06, 0.07, 0.0])
    plan = plan_attempt(user, grip, task, lying, turn, np.random.default_rng(0), start_point=start)
    assert plan.phases == ("return",) + PHASES
    np.testing.assert_allclose(plan.centre_at(0.0)[0], start, atol=1e-12)
    np.testing.assert_allclose(plan.centre_at(phase_start(plan, "lift"))[0], lying, atol=1e-12)
    axis = axis_angle_matrix(UP, plan.yaw) @ grip.virtual.axis
    assert np.max(np.abs(turn.T @ axis)) == pytest.approx(1.0, abs=1e-9)  # along one of its face normals
    np.testing.assert_allclose(plan.virtual_tips(phase_start(plan, "lift")),
                               moved_tips(hand, grip.virtual.pinched, task, plan, lying), atol=0.2e-3)  # fmt: skip


def scripted_frames(task: PickAndDropTask, plan, dt: float, drop_at: str | None = None) -> dict:
    """Per-frame records of an ideal trial: pads on either side of the grip centre, the cube held there
    from the lift until the release (or falling at the start of phase ``drop_at``), then lying at B."""
    times = np.arange(0.0, plan.duration, dt)
    phase = np.array([plan.phase_at(t) for t in times])
    centres = np.array([plan.centre_at(t)[0] for t in times])
    half = 0.5 * task.cube_size
    across = np.array([half, 0.0, 0.0])
    start, goal = task.cube_centre_start, task.floor_point(task.goal, half)
    released = np.isin(phase, RELEASED_PHASES)
    held = np.isin(phase, HOLDING_PHASES)
    if drop_at is not None:
        held &= times < phase_start(plan, drop_at)
    pos = np.where(held[:, None], centres, np.where(released[:, None], goal, start))
    if drop_at is not None:
        pos[~held & ~released & (times > phase_start(plan, "lift"))] = start + [0.03, 0.0, 0.0]
    n = len(times)
    return {"phase": phase, "cube_position": pos, "cube_rotation": np.broadcast_to(np.eye(3), (n, 3, 3)),
            "grip_centre": centres, "sim_pads": np.stack([centres - across, centres + across], axis=1),
            "palm_rotation": np.broadcast_to(np.eye(3), (n, 3, 3))}  # fmt: skip


def test_review_of_an_ideal_attempt_is_a_success_at_the_release(hand, virtual):
    user, task = make_user(0.18, **EXACT), make_task("fine")
    plan = first_plan(user, grip_of(hand, user, virtual, "fine"), task)
    dt = 1.0 / 90.0
    review = _AttemptReview(task, scripted_frames(task, plan, dt), dt)
    assert review.outcome == "success" and review.success and review.lifted and not review.dropped
    assert not review.slipped and review.grip_turn == pytest.approx(0.0, abs=1e-9)
    assert review.lift == pytest.approx(task.lift_height, abs=1e-3)
    # At rest at B from the first released frame after the jump (its speed is computed by differences).
    first_release = int(np.ceil(phase_start(plan, "release") / dt - 1e-9))
    assert review.rest_frame == first_release + 1
    assert review.final_distance == pytest.approx(0.0, abs=1e-12)


def test_review_counts_a_drop_and_a_slip(hand, virtual):
    user, task = make_user(0.18, **EXACT), make_task("fine")
    plan = first_plan(user, grip_of(hand, user, virtual, "fine"), task)
    dt = 1.0 / 90.0
    review = _AttemptReview(task, scripted_frames(task, plan, dt, drop_at="carry"), dt)
    assert review.dropped and review.lifted and review.outcome == "success"  # it still ends at B here
    frames = scripted_frames(task, plan, dt, drop_at="carry")
    frames["cube_position"] = np.where(np.isin(frames["phase"], RELEASED_PHASES)[:, None],
                                       task.cube_centre_start + [0.03, 0, 0], frames["cube_position"])  # fmt: skip
    review = _AttemptReview(task, frames, dt)
    assert review.outcome == "dropped" and not review.success
    # A cube that slides 5 mm along the fingers while held is a slip, not a drop.
    frames = scripted_frames(task, plan, dt)
    lifting = frames["phase"] == "carry"
    frames["cube_position"][lifting] += np.linspace(0.0, 0.005, lifting.sum())[:, None] * [0.0, 1.0, 0.0]
    review = _AttemptReview(task, frames, dt)
    assert review.slipped and not review.dropped and review.outcome == "success"
    # Sagging onto the floor in the last few mm of the lowering is not a drop either.
    frames = scripted_frames(task, plan, dt)
    low = (frames["phase"] == "lower") & (frames["grip_centre"][:, 1] - 0.5 * task.cube_size < 0.008)
    assert low.any()
    frames["cube_position"][low, 1] = 0.5 * task.cube_size
    review = _AttemptReview(task, frames, dt)
    assert not review.dropped and review.outcome == "success"
    assert set(OUTCOMES) >= {"success", "dropped", "not_gripped", "missed", "not_released"}


def test_bad_input_raises_naming_the_argument(hand):
    with pytest.raises(ValueError, match="cube_size"):
        PickAndDropTask("x", cube_size=-0.01, cube_mass=0.005)
    with pytest.raises(ValueError, match="cube_mass"):
        PickAndDropTask("x", cube_size=0.01, cube_mass=float("nan"))
    with pytest.raises(ValueError, match="drop_height"):
        PickAndDropTask("x", cube_size=0.01, cube_mass=0.005, drop_height=0.1)
    with pytest.raises(ValueError, match="goal"):
        PickAndDropTask("x", cube_size=0.01, cube_mass=0.005, goal=(0.0, 1.0, 2.0))
    with pytest.raises(ValueError, match="timing.reach"):
        Timing(reach=0.0)
    with pytest.raises(ValueError, match="task"):
        make_task("huge")
    with pytest.raises(ValueError, match="hand"):
        SyntheticUser("a hand")
    with pytest.raises(ValueError, match="squeeze"):
        make_user(0.18, squeeze=-0.001)
    with pytest.raises(ValueError, match="timing_variation"):
        make_user(0.18, timing_variation=1.5)
    with pytest.raises(ValueError, match="length"):
        make_user(1.8)
    user, task = make_user(0.18), make_task("fine")
    with pytest.raises(ValueError, match="strategy"):
        run_trial(hand, user, task, "magic")
    with pytest.raises(ValueError, match="user"):
        run_trial(hand, SyntheticUser(SyntheticHand(0.18, side="left")), task, "ours")
    with pytest.raises(ValueError, match="task"):
        run_trial(hand, user, "fine", "ours")
    with pytest.raises(ValueError, match="max_attempts"):
        run_trial(hand, user, task, "ours", max_attempts=0)
    with pytest.raises(ValueError, match="hand"):
        run_trial("hand", user, task, "ours")
    with pytest.raises(ValueError, match="grip"):
        run_trial(hand, user, task, "ours", grip="a grip")
