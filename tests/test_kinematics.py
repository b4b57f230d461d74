"""Skeleton, forward kinematics, the fingertip Jacobian, limits, anthropometric scaling, mirroring."""

import numpy as np
import pytest
import trimesh

import softhand as sh
from softhand.hand.anthropometry import rest_geometry
from softhand.hand.kinematics import exp_so3, log_so3
from tests.conftest import random_pose

MIRROR = np.diag([-1.0, 1.0, 1.0])


def test_skeleton_layout(hand):
    from softhand.hand.anthropometry import N_BONES
    from softhand.kernels import newton

    assert hand.bone_names[0] == "wrist" and len(hand.bone_names) == N_BONES == newton.N_BONES == 16
    np.testing.assert_array_equal(hand.parents, [-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14])
    assert hand.n_dofs == len(hand.dof_names) == hand.dof_limits.shape[0] == 27
    assert hand.dof_names[:6] == ("root_tx", "root_ty", "root_tz", "root_rx", "root_ry", "root_rz")
    assert np.all(np.isinf(hand.dof_limits[:6]))
    assert np.all(hand.dof_limits[6:, 0] < hand.dof_limits[6:, 1])
    lo, hi = hand.dof_limits[6:].T
    assert np.all(hi <= np.radians(120)) and np.all(lo >= np.radians(-25))


def test_zero_pose_is_rest_and_inside_limits(hand):
    q = hand.zero_pose()
    assert q.shape == (hand.n_dofs,)
    assert np.all((hand.dof_limits[:, 0] <= q) & (q <= hand.dof_limits[:, 1]))
    T = hand.bone_transforms(q)
    assert T.shape == (16, 4, 4)
    np.testing.assert_allclose(T[:, :3, :3], np.broadcast_to(np.eye(3), (16, 3, 3)))
    np.testing.assert_allclose(T[:, :3, 3], hand.joint_positions)
    np.testing.assert_allclose(T[0, :3, 3], 0.0)


def test_hand_length_is_wrist_crease_to_middle_tip(hand):
    tips = hand.fingertips(hand.zero_pose())
    assert np.linalg.norm(tips[2]) == pytest.approx(hand.length, rel=0.015)
    # Thumb..pinky: the middle finger is the longest, the thumb on -x for a right hand.
    assert np.argmax(np.linalg.norm(tips, axis=1)) == 2
    assert tips[0, 0] < tips[1, 0] < tips[2, 0] < tips[3, 0] < tips[4, 0]


def test_fingertips_are_on_the_skin(hand):
    tri = hand.rest_vertices[hand.surface_faces]
    tips = hand.fingertips(hand.zero_pose())
    for tip in tips:
        closest = trimesh.triangles.closest_point(tri, np.broadcast_to(tip, (len(tri), 3)))
        assert np.linalg.norm(closest - tip, axis=1).min() < 1e-6
    # ... and at the far end of each finger: no skin vertex lies further along the distal bone.
    T = hand.bone_transforms(hand.zero_pose())
    for i, b in enumerate(hand.skeleton.tip_bones):
        d = tips[i] - T[b, :3, 3]
        d /= np.linalg.norm(d)
        near = np.linalg.norm(hand.rest_vertices - tips[i], axis=1) < 0.015
        assert np.all((hand.rest_vertices[near] - tips[i]) @ d <= 1e-3)


def test_bone_transforms_are_rigid_and_follow_parents(hand):
    rng = np.random.default_rng(1)
    q = random_pose(hand, rng)
    T = hand.bone_transforms(q)
    R = T[:, :3, :3]
    np.testing.assert_allclose(R @ R.transpose(0, 2, 1), np.broadcast_to(np.eye(3), (16, 3, 3)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    rest = hand.joint_positions
    for b in range(1, 16):
        p = hand.parents[b]
        # A bone's joint is carried rigidly by its parent.
        np.testing.assert_allclose(T[b, :3, 3], T[p, :3, :3] @ (rest[b] - rest[p]) + T[p, :3, 3], atol=1e-12)
    np.testing.assert_allclose(T[0, :3, 3], q[:3])
    np.testing.assert_allclose(T[0, :3, :3], exp_so3(q[3:6]), atol=1e-12)


def test_flexion_bends_toward_the_palm(hand):
    q = hand.zero_pose()
    i = hand.dof_names.index("index_pip_flexion")
    q[i] = np.radians(60)
    tips = hand.fingertips(q) - hand.fingertips(hand.zero_pose())
    assert tips[1, 1] < -0.01, "flexed index tip moves palmward (-y for a palm-down right hand)"
    np.testing.assert_allclose(np.delete(tips, 1, axis=0), 0.0, atol=1e-15)


@pytest.mark.parametrize("seed", range(5))
def test_fingertip_jacobian_matches_central_differences(hand, seed):
    rng = np.random.default_rng(seed)
    q = random_pose(hand, rng)
    J = hand.fingertip_jacobian(q)
    assert J.shape == (15, hand.n_dofs)
    h = 1e-6
    numeric = np.stack(
        [(hand.fingertips(q + h * e) - hand.fingertips(q - h * e)).ravel() / (2 * h) for e in np.eye(hand.n_dofs)],
        axis=1,
    )
    np.testing.assert_allclose(J, numeric, atol=1e-8)
    # Sparsity: a fingertip depends on the root and on its own finger's DOFs only.
    own = np.zeros_like(J, dtype=bool)
    for i, b in enumerate(hand.skeleton.tip_bones):
        chain = {b, hand.parents[b], hand.parents[hand.parents[b]]}
        own[3 * i : 3 * i + 3, :6] = True
        own[3 * i : 3 * i + 3, 6:] = np.isin(hand.skeleton.dof_bones, list(chain))
    assert np.all(J[~own] == 0.0)


def test_rotation_vector_round_trip():
    rng = np.random.default_rng(2)
    for r in [*rng.normal(size=(20, 3)), np.array([np.pi - 1e-6, 0.0, 0.0]), np.zeros(3)]:
        if np.linalg.norm(r) > np.pi:
            r = r / np.linalg.norm(r) * (np.linalg.norm(r) % np.pi)
        np.testing.assert_allclose(exp_so3(log_so3(exp_so3(r))), exp_so3(r), atol=1e-9)


def test_thumb_can_pinch_index_within_limits(hand):
    """The thumb's DOFs and limits admit a tip-to-tip pinch (damped least squares on the Jacobian).

    Started from a half-curled index: from the flat hand the first steps extend the index away.
    """
    q = hand.zero_pose()
    for name, deg in (("index_mcp_flexion", 40), ("index_pip_flexion", 45), ("index_dip_flexion", 20)):
        q[hand.dof_names.index(name)] = np.radians(deg)
    lo, hi = hand.dof_limits.T
    free = np.array([n.startswith(("thumb", "index")) for n in hand.dof_names])
    for _ in range(200):
        tips = hand.fingertips(q)
        gap = tips[0] - tips[1]
        if np.linalg.norm(gap) < 1e-4:
            break
        J = hand.fingertip_jacobian(q)
        A = (J[0:3] - J[3:6])[:, free]
        step = A.T @ np.linalg.solve(A @ A.T + 1e-4 * np.eye(3), -gap)
        q[free] = np.clip(q[free] + 0.5 * step, lo[free], hi[free])
    assert np.linalg.norm(hand.fingertips(q)[0] - hand.fingertips(q)[1]) < 1e-3


def test_proportions_scale_with_length():
    a, b = rest_geometry(0.14), rest_geometry(0.24)
    for name in ("joint_positions", "bone_ends", "tips"):
        np.testing.assert_allclose(getattr(a, name) * (0.24 / 0.14), getattr(b, name), atol=1e-12)
    np.testing.assert_allclose(a.radii * (0.24 / 0.14), b.radii, atol=1e-12)
    assert np.linalg.norm(b.tips[2]) == pytest.approx(0.24, rel=1e-12)


def test_left_hand_is_the_mirror_image(hand):
    left = sh.mirror_hand(hand)
    assert left.side == "left"
    np.testing.assert_allclose(left.rest_vertices, hand.rest_vertices @ MIRROR)
    from softhand.hand.tetmesh import signed_volumes

    assert np.all(signed_volumes(left.rest_vertices, left.tets) > 0)
    assert left.volume() == pytest.approx(hand.volume(), rel=1e-12)
    rng = np.random.default_rng(3)
    q = random_pose(hand, rng)
    q_left = q.copy()
    q_left[0:3] = MIRROR @ q[0:3]
    q_left[3:6] = -(MIRROR @ q[3:6])  # a rotation vector is a pseudovector
    np.testing.assert_allclose(left.fingertips(q_left), hand.fingertips(q) @ MIRROR, atol=1e-12)
    T, TL = hand.bone_transforms(q), left.bone_transforms(q_left)
    np.testing.assert_allclose(TL[:, :3, :3], MIRROR @ T[:, :3, :3] @ MIRROR, atol=1e-12)
    np.testing.assert_allclose(TL[:, :3, 3], T[:, :3, 3] @ MIRROR, atol=1e-12)
    assert sh.mirror_hand(left).side == "right"


@pytest.mark.parametrize("bad", [np.zeros(5), np.zeros((27, 1)), np.full(27, np.nan)])
def test_bad_pose_raises(hand, bad):
    with pytest.raises(ValueError, match="q"):
        hand.fingertips(bad)
    with pytest.raises(ValueError, match="q"):
        hand.fingertip_jacobian(bad)


def test_left_jacobian_is_accurate_at_every_angle():
    """exp(r + dr) = exp(J_l(r) dr) exp(r) to second order, also near the small-angle series switch."""
    rng = np.random.default_rng(4)
    from softhand.hand.kinematics import left_jacobian_so3

    for scale in (1e-7, 1e-6, 9.9e-4, 1.1e-3, 0.3, 2.5):
        r = rng.normal(size=3)
        r *= scale / np.linalg.norm(r)
        dr = rng.normal(size=3) * 1e-6
        lhs = exp_so3(r + dr)
        rhs = exp_so3(left_jacobian_so3(r) @ dr) @ exp_so3(r)
        assert np.abs(lhs - rhs).max() < 1e-11


def test_left_jacobian_matches_its_taylor_series_at_small_angles():
    """J_l(r) = I + a k + b k^2 with a = (1 - cos t) / t^2 and b = (t - sin t) / t^3; below t = 0.01
    their series to t^6 are exact in float64, on either side of the code's switch at t = 1e-3."""
    from softhand.hand.kinematics import left_jacobian_so3, skew

    u = np.array([0.36, -0.48, 0.8])
    for theta in (1e-7, 1e-5, 1e-4, 9.9e-4, 1.1e-3, 0.01):
        k = skew(theta * u)
        t2 = theta**2
        a = 1 / 2 - t2 / 24 + t2**2 / 720 - t2**3 / 40320
        b = 1 / 6 - t2 / 120 + t2**2 / 5040 - t2**3 / 362880
        np.testing.assert_allclose(left_jacobian_so3(theta * u), np.eye(3) + a * k + b * (k @ k), rtol=0, atol=2e-16)


def test_joint_angles_invert_bone_transforms(hand):
    rng = np.random.default_rng(6)
    from softhand.hand.kinematics import joint_angles

    for _ in range(5):
        q = random_pose(hand, rng)
        q[3:6] = q[3:6] / max(1.0, np.linalg.norm(q[3:6]) / 3.0)  # a rotation vector of norm < pi
        np.testing.assert_allclose(joint_angles(hand.skeleton, hand.bone_transforms(q)), q, atol=1e-10)


def test_tips_of_the_simulated_bones_match_the_kinematic_tips(hand):
    """``kinematics.tips_of_transforms`` reads tips off bone transforms; on a pose's own transforms it must give
    that pose's fingertips."""
    from softhand.hand.kinematics import tips_of_transforms

    rng = np.random.default_rng(7)
    for _ in range(5):
        q = random_pose(hand, rng)
        np.testing.assert_allclose(tips_of_transforms(hand.skeleton, hand.bone_transforms(q)), hand.fingertips(q), atol=1e-12)
