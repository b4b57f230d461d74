"""How thick the skin is under each boundary face: a ray from just below the face's centroid, along
the inward normal, to the first other face it meets (the tet mesh's quality check, softhand/hand.py)."""

import warp as wp

from . import MODULE_OPTIONS

wp.set_module_options(MODULE_OPTIONS)


@wp.kernel
def thickness_below_faces(
    mesh: wp.uint64,
    centroids: wp.array(dtype=wp.vec3),
    inward: wp.array(dtype=wp.vec3),
    start_depth: float,
    max_depth: float,
    thickness: wp.array(dtype=float),
):
    """``thickness[f]`` (m): distance from face ``f`` along ``inward[f]`` to the next face, or
    ``max_depth`` if none is nearer. The ray starts ``start_depth`` below the face so that it does
    not hit the face itself."""
    f = wp.tid()
    query = wp.mesh_query_ray(mesh, centroids[f] + inward[f] * start_depth, inward[f], max_depth)
    thickness[f] = max_depth
    if query.result:
        thickness[f] = start_depth + query.t
