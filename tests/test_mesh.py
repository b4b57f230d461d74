"""The tetrahedral skin: closed outward surface, positive good tets, volume, attachment, scaling."""

import numpy as np
import pytest
import trimesh

import softhand as sh
from softhand.hand.tetmesh import boundary_faces, mean_ratio_quality, signed_volumes, winding_numbers


def surface_mesh(hand: sh.Hand) -> trimesh.Trimesh:
    return trimesh.Trimesh(hand.rest_vertices, hand.surface_faces, process=False)


def check_mesh(hand: sh.Hand) -> None:
    surf = surface_mesh(hand)
    assert surf.is_watertight and surf.is_winding_consistent
    assert surf.volume > 0.0, "surface faces must wind outward"
    # Outward, checked locally too: a point just outside each face's centroid is outside the surface.
    tri = hand.rest_vertices[hand.surface_faces]
    centroids = tri.mean(axis=1)
    outside = centroids + 1e-4 * surf.face_normals
    inside = centroids - 1e-4 * surf.face_normals
    w_out = winding_numbers(outside[::5], hand.rest_vertices, hand.surface_faces)
    w_in = winding_numbers(inside[::5], hand.rest_vertices, hand.surface_faces)
    np.testing.assert_allclose(w_out, 0.0, atol=0.05)
    np.testing.assert_allclose(w_in, 1.0, atol=0.05)
    assert np.all(signed_volumes(hand.rest_vertices, hand.tets) > 0.0)
    assert mean_ratio_quality(hand.rest_vertices, hand.tets).min() > 0.2
    np.testing.assert_array_equal(np.sort(np.sort(boundary_faces(hand.tets), 1), 0), np.sort(np.sort(hand.surface_faces, 1), 0))
    # Every node belongs to a tet.
    assert len(np.unique(hand.tets)) == hand.n_vertices


def test_shipped_mesh_is_closed_positive_and_good(hand):
    check_mesh(hand)
    assert 2000 <= hand.n_tets <= 6000


def test_tet_volume_matches_surface(hand):
    v = hand.volume()
    assert v == pytest.approx(surface_mesh(hand).volume, rel=1e-9)
    assert v == pytest.approx(hand.design_volume, rel=0.02)


def test_attachment_ties_interior_nodes_to_every_bone(hand):
    a = hand.attachment
    counts = np.bincount(a.bones, minlength=16)
    assert np.all(counts >= 6)
    assert len(np.unique(a.nodes)) == len(a.nodes), "a node is carried by one bone"
    np.testing.assert_allclose(hand.joint_positions[a.bones] + a.local, hand.rest_vertices[a.nodes], atol=1e-12)
    surface = np.zeros(hand.n_vertices, dtype=bool)
    surface[hand.surface_faces] = True
    assert np.mean(~surface[a.nodes]) > 0.7, "attachment is mostly interior nodes"
    # Nodes lie near their bone: within the skin radius of the bone's axis.
    for b in range(1, 16):
        p = hand.rest_vertices[a.nodes[a.bones == b]]
        s, e = hand.joint_positions[b], hand.bone_ends[b]
        t = np.clip((p - s) @ (e - s) / np.sum((e - s) ** 2), 0, 1)
        d = np.linalg.norm(p - (s + t[:, None] * (e - s)), axis=1)
        assert d.max() < 1.2 * hand.bone_radii[b]


@pytest.mark.slow
def test_built_hands_are_valid_and_volume_scales_with_length_cubed(built_pair, hand):
    small, large = built_pair
    for h in built_pair:
        check_mesh(h)
        assert h.volume() == pytest.approx(h.design_volume, rel=0.02)
        assert 1500 <= h.n_tets <= 3500, "coarse is of the order of the paper's 2,291 tets"
    # The designed skin scales exactly with length (the grid scales too); the tets follow within 3%.
    assert small.design_volume / small.length**3 == pytest.approx(hand.design_volume / hand.length**3, rel=2e-3)
    assert large.design_volume / large.length**3 == pytest.approx(hand.design_volume / hand.length**3, rel=2e-3)
    assert small.volume() / small.length**3 == pytest.approx(large.volume() / large.length**3, rel=0.03)
    assert large.side == "left" and small.side == "right"
    # The left hand's thumb is on +x, the right's on -x.
    assert large.fingertips(large.zero_pose())[0, 0] > 0 > small.fingertips(small.zero_pose())[0, 0]


def test_unusable_tet_meshes_are_recognised(hand):
    from softhand.hand.model import RESOLUTIONS, _tet_mesh_defect

    v, t, f = hand.rest_vertices, hand.tets, hand.surface_faces
    edge = RESOLUTIONS[hand.resolution].edge_length_fac * float(np.linalg.norm(np.ptp(v, axis=0)))
    assert _tet_mesh_defect(v, t, f, hand.design_volume, edge) is None
    assert "closed" in _tet_mesh_defect(v, t, f[1:], hand.design_volume, edge), "a hole in the boundary"
    flipped = t.copy()
    flipped[0] = flipped[0][[0, 2, 1, 3]]
    assert "inverted" in _tet_mesh_defect(v, flipped, f, hand.design_volume, edge)
    assert "volume" in _tet_mesh_defect(v, t, f, 1.05 * hand.design_volume, edge), "5% of the volume missing"
    assert "tets" in _tet_mesh_defect(v, t, f, hand.design_volume, 2.0 * edge), "8x the tets a 2x longer edge asks for"


def test_a_sliver_of_skin_and_a_poor_tet_are_recognised(monkeypatch):
    from softhand.hand import model as hand_module

    cube = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    tets = np.array([[0, 1, 3, 5], [0, 3, 2, 6], [0, 5, 4, 6], [3, 6, 7, 5], [0, 3, 6, 5]])
    inverted = signed_volumes(cube, tets) < 0
    tets[inverted] = tets[inverted][:, [0, 2, 1, 3]]
    faces = boundary_faces(tets)
    assert hand_module._tet_mesh_defect(0.01 * cube, tets, faces, 1e-6, 0.01) is None, "a 1 cm cube is fine"
    slab = 0.01 * cube * [1.0, 1.0, 0.005]  # 10 x 10 x 0.05 mm
    assert "quality" in hand_module._tet_mesh_defect(slab, tets, faces, 5e-9, 5e-4)
    monkeypatch.setattr(hand_module, "MIN_TET_QUALITY", 0.0)
    assert "thinner" in hand_module._tet_mesh_defect(slab, tets, faces, 5e-9, 5e-4)
