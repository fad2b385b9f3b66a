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
