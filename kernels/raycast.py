"""A small ray caster: one thread per pixel, a pinhole camera, triangles in one ``wp.Mesh`` and an
analytic floor, Lambert shading with ambient light and a shadow ray toward a directional light.

Camera: eye ``eye`` (m), orthonormal basis ``right``, ``up``, ``forward`` (the viewing direction);
``tan_half_fov`` is ``tan(vertical field of view / 2)``. Pixel ``(row, col)`` of a ``height x width``
image looks through the point ``(2 (col + 0.5) / width - 1) tan_half_fov aspect`` along ``right`` and
``(1 - 2 (row + 0.5) / height) tan_half_fov`` along ``up`` at unit distance along ``forward``
(row 0 is the top of the image).

Shading: a surface of albedo ``c`` with unit normal ``n`` (turned toward the viewer) gets
``c (ambient + (1 - ambient) max(n . light, 0) lit)``, ``lit`` 0 when a ray from the point toward the
light hits a triangle, else 1. Triangles are shaded with vertex normals interpolated over the face,
except where those differ from the face's normal by more than a crease (a box's corners), where the
face normal is used. The floor is the plane ``y = floor_height`` inside ``floor_min <= (x, z) <=
floor_max``, a checkerboard of squares of ``checker_size`` metres. Rays that hit nothing get
``background``. Colours are linear RGB in [0, 1].
"""

import warp as wp

from . import MODULE_OPTIONS

wp.set_module_options(MODULE_OPTIONS)

NO_HIT = wp.constant(1.0e30)


@wp.func
def _shade(albedo: wp.vec3, normal: wp.vec3, lit: float, light_dir: wp.vec3, ambient: float):
    diffuse = wp.max(wp.dot(normal, light_dir), 0.0) * lit
    return albedo * (ambient + (1.0 - ambient) * diffuse)


@wp.func
def _lit(mesh: wp.uint64, point: wp.vec3, normal: wp.vec3, light_dir: wp.vec3, offset: float):
    """1 if the light reaches ``point`` (on a surface of outward ``normal``), else 0."""
    if wp.dot(normal, light_dir) <= 0.0:
        return 0.0
    if wp.mesh_query_ray_anyhit(mesh, point + normal * offset, light_dir, NO_HIT):
        return 0.0
    return 1.0


@wp.kernel
def render_image(
    # scene
    mesh: wp.uint64,
    indices: wp.array(dtype=wp.int32),
    vertex_normals: wp.array(dtype=wp.vec3),
    face_material: wp.array(dtype=wp.int32),
    material_color: wp.array(dtype=wp.vec3),
    crease_cos: float,
    floor_enabled: int,
    floor_height: float,
    floor_min: wp.vec2,
    floor_max: wp.vec2,
    checker_size: float,
    floor_color_a: wp.vec3,
    floor_color_b: wp.vec3,
    background: wp.vec3,
    # light
    light_dir: wp.vec3,
    ambient: float,
    shadow_offset: float,
    # camera
    eye: wp.vec3,
    right: wp.vec3,
    up: wp.vec3,
    forward: wp.vec3,
    tan_half_fov: float,
    # out
    image_out: wp.array2d(dtype=wp.vec3),
):
    row, col = wp.tid()
    height = float(image_out.shape[0])
    width = float(image_out.shape[1])
    sx = (2.0 * (float(col) + 0.5) / width - 1.0) * tan_half_fov * width / height
    sy = (1.0 - 2.0 * (float(row) + 0.5) / height) * tan_half_fov
    d = wp.normalize(forward + sx * right + sy * up)

    t_mesh = float(NO_HIT)
    hit = wp.mesh_query_ray(mesh, eye, d, NO_HIT)
    if hit.result:
        t_mesh = hit.t

    t_floor = float(NO_HIT)
    if floor_enabled != 0 and d[1] != 0.0:
        t = (floor_height - eye[1]) / d[1]
        p = eye + t * d
        inside = p[0] >= floor_min[0] and p[0] <= floor_max[0] and p[2] >= floor_min[1] and p[2] <= floor_max[1]
        if t > 0.0 and inside:
            t_floor = t

    color = background
    if t_mesh < t_floor:
        p = eye + t_mesh * d
        n_face = hit.normal
        if wp.dot(n_face, d) > 0.0:
            n_face = -n_face
        f = hit.face
        n = (
            hit.u * vertex_normals[indices[3 * f]]
            + hit.v * vertex_normals[indices[3 * f + 1]]
            + (1.0 - hit.u - hit.v) * vertex_normals[indices[3 * f + 2]]
        )
        if wp.dot(n, n_face) < 0.0:
            n = -n
        n = wp.normalize(n)
        if wp.dot(n, n_face) < crease_cos:
            n = n_face
        lit = _lit(mesh, p, n_face, light_dir, shadow_offset)
        color = _shade(material_color[face_material[f]], n, lit, light_dir, ambient)
    elif t_floor < NO_HIT:
        p = eye + t_floor * d
        n = wp.vec3(0.0, 1.0, 0.0)
        if d[1] > 0.0:
            n = -n
        cell = int(wp.floor(p[0] / checker_size)) + int(wp.floor(p[2] / checker_size))
        albedo = floor_color_a
        if cell % 2 != 0:
            albedo = floor_color_b
        lit = _lit(mesh, p, n, light_dir, shadow_offset)
        color = _shade(albedo, n, lit, light_dir, ambient)
    image_out[row, col] = color
