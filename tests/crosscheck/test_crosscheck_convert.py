"""The converter: same polygons and normals as the scanline renderer; true surfaces; and the
conventions both renderers share (checked against the scanline renderer itself)."""

from __future__ import annotations

import numpy as np
import pytest
from crosscheck_testing import ROOT

from scanline.prepare import prepare_scene
from scanline.scene import load_scene, parse_scene
from scanline.triangulate import triangulate


def test_same_mesh_uses_the_prepared_corners_and_normals(mitsuba):
    from crosscheck import to_mitsuba as tm

    scene = load_scene(ROOT / "scenes/thesis/spheres.toml")
    for technique in ("flat", "phong"):
        prepared = prepare_scene(scene, shading=technique)
        shapes = tm.mesh_shapes(scene, shading=technique, specular="blinn")
        assert len(shapes) == len(scene.objects)
        params = mitsuba.traverse(shapes["object_000"])
        p = np.array(params["vertex_positions"]).reshape(-1, 3)
        n = np.array(params["vertex_normals"]).reshape(-1, 3)
        corners, triangle_face = triangulate(prepared)
        mine = corners[prepared.face_object[triangle_face] == 0]
        # one Mitsuba vertex per triangle corner, in order, with that corner's normal
        np.testing.assert_allclose(p, prepared.p_world[prepared.corner_vertex[mine]].reshape(-1, 3),
                                   rtol=0, atol=1e-6)  # fmt: skip
        np.testing.assert_allclose(n, prepared.n_corner_world[mine].reshape(-1, 3), atol=1e-6)
        if technique == "flat":
            # flat: every triangle's three normals are its face's Newell normal
            tri_n = n.reshape(-1, 3, 3)
            assert np.allclose(tri_n[:, 0], tri_n[:, 1]) and np.allclose(tri_n[:, 0], tri_n[:, 2])
        else:
            assert not np.allclose(n.reshape(-1, 3, 3)[:, 0], n.reshape(-1, 3, 3)[:, 1])
        assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-6)


def test_true_surfaces(mitsuba):
    from crosscheck import to_mitsuba as tm

    spheres = load_scene(ROOT / "scenes/thesis/spheres.toml")
    shapes = tm.true_surface_shapes(spheres, specular="blinn")
    assert all(s["type"] == "sphere" for s in shapes.values())  # analytic, similarity placed
    squashed = parse_scene(
        "[camera]\neye = [0, 0, 3]\nlook_at = [0, 0, 0]\n"
        '[[objects]]\nprimitive = "sphere"\nscale = [1.0, 0.5, 1.0]\n'
        '[[objects]]\nprimitive = "cylinder"\nscale = [1.0, 2.0, 0.5]\n[[objects]]\nprimitive = "cube"\n'
        '[[objects]]\nprimitive = "cylinder"\nscale = [1.0, 2.0, 1.0]\n[[objects]]\nprimitive = "plane"\n'
    )
    shapes = tm.true_surface_shapes(squashed, specular="blinn")
    fine = [mitsuba.traverse(shapes[f"object_{i:03d}"])["faces"] for i in range(3)]
    # the squashed sphere and the elliptic cylinder become very fine meshes; the cube stays 12 triangles
    assert len(fine[0]) // 3 > 100_000 and len(fine[1]) // 3 > 4000 and len(fine[2]) == 36
    # a round cylinder is Mitsuba's analytic cylinder with two disk caps; the plane a rectangle
    assert [shapes[f"object_003{part}"]["type"] for part in ("", "_top", "_bottom")] == ["cylinder", "disk", "disk"]
    assert shapes["object_004"]["type"] == "rectangle"
    with_mesh = parse_scene(
        "[camera]\neye = [0, 0, 3]\nlook_at = [0, 0, 0]\n"
        "[[objects]]\npoints = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]\nfaces = [[0, 1, 2]]\n"
    )
    with pytest.raises(tm.NoTrueSurface):
        tm.true_surface_shapes(with_mesh, specular="blinn")


def test_parallel_view_of_an_open_sheet_from_behind_matches_scanline_phong_exactly(mitsuba):
    """Orthographic: screen-space interpolation is perspective-correct, so Phong must agree to
    float precision, which checks the parallel camera, two-sided shading of the back of an
    open object, Warn's cone and flaps, and the spot exponent all at once."""
    import scanline
    from crosscheck import metrics
    from crosscheck import to_mitsuba as tm

    scene = load_scene(ROOT / "scenes/technique/open-plane-warn.toml")
    # the sheet is seen from its back side: its normal faces away from the viewer
    normal = scene.objects[0].world_from_model[:3, :3] @ np.array([0.0, 1.0, 0.0])
    assert normal @ (scene.camera.eye - scene.camera.look_at) < 0
    frame = scanline.render(scene, scanline.RenderOptions(width_px=96, height_px=72, shading="phong"))
    got = tm.render(tm.mitsuba_scene(scene, reference="same-mesh", shading="phong",
                                     width_px=96, height_px=72))  # fmt: skip
    m = metrics.compare(frame.rgb, got)
    assert m.max_abs_linear < 1e-5 and m.frac_over_1_255 == 0.0
    assert frame.rgb.std() > 0.05  # and the image is not uniform


def test_perspective_phong_differs_only_by_interpolation(mitsuba):
    """Perspective, Phong: the same mesh differs only where screen-space and
    perspective-correct interpolation of the normal disagree: small, and largest away from
    the vertices."""
    import scanline
    from crosscheck import metrics
    from crosscheck import to_mitsuba as tm

    scene = load_scene(ROOT / "scenes/thesis/spheres.toml")
    frame = scanline.render(scene, scanline.RenderOptions(width_px=120, height_px=120, shading="phong"))
    got = tm.render(tm.mitsuba_scene(scene, reference="same-mesh", shading="phong",
                                     width_px=120, height_px=120))  # fmt: skip
    m = metrics.compare(frame.rgb, got)
    assert 0.0 < m.max_abs < 0.01 and m.psnr_db > 70.0


# --- mirroring transforms (issue 16) ---------------------------------------------------------

#: A mirroring placement (negative determinant): per-axis scales, and a uniform one, which
#: keeps a sphere analytic (a similarity) while it mirrors.
MIRRORING = {"uneven": [-1.5, 1.0, 1.2], "uniform": -1.2}
PLACEMENT = {"rotate": [20.0, -35.0, 10.0], "translate": [0.3, -0.2, 0.7]}


def _true_surface_samples(kind: str, rng) -> tuple[np.ndarray, np.ndarray]:
    """Model-space points on the primitive's true surface, away from its edges, and their
    outward unit normals: (N, 3) each."""
    count = 48
    phi = rng.uniform(0.0, 2.0 * np.pi, count)
    radial = np.c_[np.cos(phi), np.zeros(count), -np.sin(phi)]
    up = np.tile([0.0, 1.0, 0.0], (count, 1))
    if kind == "sphere":
        u = rng.normal(size=(count, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        return 0.5 * u, u
    if kind == "plane":
        return np.c_[rng.uniform(-0.45, 0.45, count), np.zeros(count), rng.uniform(-0.45, 0.45, count)], up
    if kind == "cube":
        axis, side = rng.integers(0, 3, count), rng.choice([-1.0, 1.0], count)
        p = rng.uniform(-0.45, 0.45, (count, 3))
        n = np.zeros((count, 3))
        p[np.arange(count), axis] = 0.5 * side
        n[np.arange(count), axis] = side
        return p, n
    y = rng.uniform(-0.45, 0.45, count)[:, None]
    cap_r = 0.45 * np.sqrt(rng.uniform(0.0, 1.0, count))[:, None]
    if kind == "cylinder":
        side = rng.choice([-1.0, 1.0], count)[:, None]
        return np.vstack([0.5 * radial + y * up, cap_r * radial + 0.5 * side * up]), np.vstack([radial, side * up])
    if kind == "cone":  # radius 0.5 (0.5 - y); normal (2 radial + up) / sqrt 5 on the side
        side = 0.5 * (0.5 - y) * radial + y * up
        return np.vstack([side, cap_r * radial - 0.5 * up]), np.vstack([(2.0 * radial + up) / np.sqrt(5.0), -up])
    raise AssertionError(kind)


@pytest.mark.parametrize("reference", ["same-mesh", "true-surface"])
@pytest.mark.parametrize("mirror", list(MIRRORING))
@pytest.mark.parametrize("kind", ["sphere", "cylinder", "cone", "cube", "plane"])
def test_mirrored_primitives_face_outwards_in_both_references(mitsuba, kind, mirror, reference):
    """Under a mirroring transform, a ray fired at a point of the true surface against its
    outward normal meets the reference's surface there with both its geometric and shading
    normals outward (the same-mesh polygons follow ``prepare_scene``'s rewinding; the true
    surface's analytic shapes, fine meshes and polyhedra must do so too), the true surface's
    shading normal within 0.01 rad of the true one."""
    from crosscheck import to_mitsuba as tm
    from tests.scene_text import light, scene_object, scene_text

    body = scene_object(primitive=kind, scale=MIRRORING[mirror], **PLACEMENT) + light("point", position=[0.0, 3.0, 4.0])
    scene = parse_scene(scene_text(body))
    w = scene.objects[0].world_from_model
    assert np.linalg.det(w[:3, :3]) < 0
    p_model, n_model = _true_surface_samples(kind, np.random.default_rng(16))
    p_world = p_model @ w[:3, :3].T + w[:3, 3]
    n_world = n_model @ np.linalg.inv(w[:3, :3])  # the inverse transpose keeps normals outward
    n_world /= np.linalg.norm(n_world, axis=1, keepdims=True)
    reference_scene = tm.mitsuba_scene(scene, reference=reference, width_px=8, height_px=8)
    origin, direction = p_world + 2.0 * n_world, -n_world
    lanes = [[mitsuba.Float(np.ascontiguousarray(c, dtype=np.float32)) for c in a.T] for a in (origin, direction)]
    si = reference_scene.ray_intersect(mitsuba.Ray3f(mitsuba.Point3f(*lanes[0]), mitsuba.Vector3f(*lanes[1])))
    assert np.asarray(si.is_valid()).all()
    geometric = np.asarray(si.n).reshape(3, -1).T
    shading = np.asarray(si.sh_frame.n).reshape(3, -1).T
    # the coarse same-mesh facets lean at most a few degrees from the true normal
    assert (np.einsum("ij,ij->i", geometric, n_world) > 0.9).all()
    assert (np.einsum("ij,ij->i", shading, n_world) > 0.9).all()
    if reference == "true-surface":
        # exact, or interpolated across a fine tessellation's facets (pi / 2048 or 1024 wide):
        # within 0.01 rad of the true normal (the cone's apex corners once missed by 0.05)
        assert (np.einsum("ij,ij->i", shading, n_world) > np.cos(0.01)).all()


@pytest.mark.parametrize("kind", ["cube", "sphere"])
def test_a_mirrored_symmetric_object_matches_the_reference_as_the_unmirrored_one_does(mitsuba, kind):
    """Parallel camera, Phong: the scanline renderer and the same-mesh reference agree to
    float precision on the mirrored cube or sphere (both read the rewound polygons), and both
    render it as the unmirrored object."""
    import scanline
    from crosscheck import metrics
    from crosscheck import to_mitsuba as tm
    from tests.scene_text import light, scene_object, scene_text

    camera = 'eye = [2.2, 1.8, 3.0]\nlook_at = [0.0, 0.0, 0.0]\nprojection = "parallel"\nview_height = 2.6'
    images = {}
    for scale in (1.4, [-1.4, 1.4, 1.4]):
        body = scene_object(primitive=kind, scale=scale, rotate={"y": 20.0}, material={"kd": 0.7, "ks": 0.3, "n": 12})
        body += light("ambient", intensity=0.3) + light("point", position=[4.0, 5.0, 3.0], intensity=7.0)
        scene = parse_scene(scene_text(body, width=64, height=64, camera=camera))
        ours = scanline.render(scene, scanline.RenderOptions(shading="phong")).rgb
        theirs = tm.render(tm.mitsuba_scene(scene, reference="same-mesh", shading="phong"))
        m = metrics.compare(ours, theirs)
        assert m.max_abs_linear < 1e-5 and m.frac_over_1_255 == 0.0, scale
        images[str(scale)] = ours, theirs
    (ours, theirs), (ours_mirrored, theirs_mirrored) = images.values()
    assert ours.std() > 0.05
    np.testing.assert_allclose(ours_mirrored, ours, rtol=0, atol=1e-6)
    np.testing.assert_allclose(theirs_mirrored, theirs, rtol=0, atol=1e-5)
