"""The true-surface reference: analytic shapes placed exactly, no ray slipping between facets,
and closed objects' back faces culled (the two defects of issue 8)."""

from __future__ import annotations

import numpy as np
import pytest
from crosscheck_testing import ROOT

from scanline.primitives import PRIMITIVES
from scanline.scene import load_scene, parse_scene

#: Full-size pixels where the 2048-side fine cylinder let the centre ray through an edge.
SLIPPED = {
    "cylinder-spots": [(396, 290), (324, 477)],
    "cylinder-point": [(627, 471), (635, 657)],
}
#: A cylinder-point pixel whose ray grazes the bottom rim (1.000004 x the radius) and met the
#: inside of the bottom cap.
GRAZING = ("cylinder-point", (542, 803))


def _ray(mi, origin, direction):
    """Rays of (N, 3) origins and directions (world space)."""

    def lanes(a):
        return [mi.Float(np.ascontiguousarray(c, dtype=np.float32)) for c in np.asarray(a).T]

    return mi.Ray3f(mi.Point3f(*lanes(origin)), mi.Vector3f(*lanes(direction)))


def _rows(vectors) -> np.ndarray:
    """A Dr.Jit 3-vector of N lanes as (N, 3)."""
    return np.asarray(vectors).reshape(3, -1).T


def _scene(name):
    return load_scene(ROOT / f"scenes/thesis/{name}.toml")


def _mitsuba(scene, **kwargs):
    from crosscheck import to_mitsuba as tm

    return tm.mitsuba_scene(scene, reference="true-surface", **kwargs)


@pytest.mark.parametrize("name", sorted(SLIPPED))
def test_rays_through_the_fine_meshs_vertices_and_edges_hit_the_wall(mitsuba, name):
    from crosscheck import to_mitsuba as tm

    scene = _scene(name)
    cylinder = next(o for o in scene.objects if (o.primitive or {}).get("kind") == "cylinder")
    fine = PRIMITIVES["cylinder"].build(**tm.FINE["cylinder"])
    sides = tm.FINE["cylinder"]["sides"]
    top, bottom = fine.points[:sides], fine.points[sides : 2 * sides]
    # points on every vertical edge between two wall quads (the rims themselves are the edges
    # between wall and cap, where either may take the ray: both are the object)
    heights = np.linspace(0.0, 1.0, 9)[1:-1, None, None]
    p_model = (bottom + heights * (top - bottom)).reshape(-1, 3)
    p_world = p_model @ cylinder.world_from_model[:3, :3].T + cylinder.world_from_model[:3, 3]
    n_world = np.c_[p_model[:, 0], np.zeros(len(p_model)), p_model[:, 2]] @ np.linalg.inv(cylinder.world_from_model[:3, :3])
    eye = scene.camera.eye
    # in view, and not within 0.6 degrees of the silhouette (where float32 decides hit or miss)
    to_eye = (eye - p_world) / np.linalg.norm(eye - p_world, axis=1, keepdims=True)
    seen = np.einsum("ij,ij->i", n_world, to_eye) > 0.01 * np.linalg.norm(n_world, axis=1)
    target = p_world[seen]
    direction = (target - eye) / np.linalg.norm(target - eye, axis=1, keepdims=True)
    reference = _mitsuba(scene, width_px=64, height_px=64)  # held: Dr.Jit evaluates lazily
    si = reference.ray_intersect(_ray(mitsuba, np.repeat(eye[None], len(target), 0), direction))
    assert len(target) > 3000
    assert np.asarray(si.is_valid()).all()
    # the wall's outside, where it was aimed (float32 puts grazing hits a little along the ray)
    hit_model = (_rows(si.p) - cylinder.world_from_model[:3, 3]) @ np.linalg.inv(cylinder.world_from_model[:3, :3]).T
    np.testing.assert_allclose(np.hypot(hit_model[:, 0], hit_model[:, 2]), 0.5, rtol=1e-4)
    assert (np.abs(hit_model[:, 1]) <= 0.5).all()
    np.testing.assert_allclose(np.asarray(si.t), np.linalg.norm(target - eye, axis=1), rtol=2e-4)
    assert (np.einsum("ij,ij->i", _rows(si.n), direction) < 0).all()  # its outside, facing the eye


@pytest.mark.parametrize("name", sorted(SLIPPED))
def test_the_pixels_that_slipped_through_show_the_front_wall(mitsuba, name):
    from crosscheck import to_mitsuba as tm

    scene = _scene(name)
    image = tm.render(_mitsuba(scene, width_px=900, height_px=900))
    for x, y in SLIPPED[name]:
        around = image[y - 1 : y + 2, x - 1 : x + 2].reshape(-1, 3)
        # lit like its neighbours on the wall, not the far wall's inside (several times darker)
        np.testing.assert_allclose(image[y, x], np.median(around, axis=0), rtol=0.05, err_msg=f"pixel {x, y}")
        assert not np.allclose(image[y, x], scene.camera.background_linear)


def test_a_ray_grazing_the_rim_shows_the_background_not_the_caps_inside(mitsuba):
    from crosscheck import to_mitsuba as tm

    name, (x, y) = GRAZING
    scene = _scene(name)
    image = tm.render(_mitsuba(scene, width_px=900, height_px=900))
    np.testing.assert_array_equal(image[y, x], scene.camera.background_linear.astype(np.float32))


@pytest.mark.parametrize(("kind", "reference"), [("cube", "same-mesh"), ("sphere", "true-surface"),
                                                  ("cylinder", "true-surface"), ("cylinder", "same-mesh")])  # fmt: skip
def test_closed_objects_back_faces_are_culled_open_ones_are_shaded(mitsuba, kind, reference):
    """A camera inside an object: closed, it sees nothing of it (the scanline renderer culls
    every face); open, it sees the inside, shaded two-sided."""
    from crosscheck import to_mitsuba as tm

    images = {}
    for closed in ("closed", "open"):
        scene = parse_scene(
            "[camera]\neye = [0, 0, 0]\nlook_at = [0, 0, -1]\nfov = 60\nwidth = 16\nheight = 16\n"
            "background = [0.25, 0.5, 0.75]\n"
            f'[[objects]]\nprimitive = "{kind}"\nscale = 4.0\ntype = "{closed}"\n'
            "material = { ka = 0.2, kd = 0.6 }\n"
            '[[lights]]\ntype = "ambient"\nintensity = 1.0\n'
            '[[lights]]\ntype = "point"\nposition = [0.5, 0.5, 0.5]\nintensity = 1.0\n'
        )
        images[closed] = tm.render(tm.mitsuba_scene(scene, reference=reference, shading="phong"))
    background = np.array([0.25, 0.5, 0.75], np.float32)
    assert (images["closed"] == background).all()
    assert not np.isclose(images["open"], background).all(axis=-1).any()


def _surface_samples(kind, rng):
    """Model-space points on the primitive's true surface, their outward normals, and points
    just beyond its extent (on the surface's continuation) with the same normals."""
    if kind == "plane":
        inside = np.c_[rng.uniform(-0.49, 0.49, 64), np.zeros(64), rng.uniform(-0.49, 0.49, 64)]
        beyond = np.c_[rng.choice([-0.52, 0.52], 64), np.zeros(64), rng.uniform(-0.49, 0.49, 64)]
        up = np.tile([0.0, 1.0, 0.0], (64, 1))
        return inside, up, beyond, up
    phi = rng.uniform(0.0, 2.0 * np.pi, 64)
    radial = np.c_[np.cos(phi), np.zeros(64), -np.sin(phi)]
    wall = 0.5 * radial + np.c_[np.zeros(64), rng.uniform(-0.49, 0.49, 64), np.zeros(64)]
    wall_beyond = 0.5 * radial + np.c_[np.zeros(64), rng.choice([-0.52, 0.52], 64), np.zeros(64)]
    r = 0.49 * np.sqrt(rng.uniform(0.0, 1.0, 64))[:, None]
    side = rng.choice([-1.0, 1.0], 64)[:, None]
    caps = r * radial + 0.5 * side * [0.0, 1.0, 0.0]
    caps_beyond = 0.52 * radial + 0.5 * side * [0.0, 1.0, 0.0]
    cap_n = side * [0.0, 1.0, 0.0]
    return np.vstack([wall, caps]), np.vstack([radial, cap_n]), np.vstack([wall_beyond, caps_beyond]), np.vstack(
        [radial, cap_n]
    )


@pytest.mark.parametrize("mirrored", [False, True], ids=["proper", "mirrored"])
@pytest.mark.parametrize("kind", ["cylinder", "plane"])
def test_analytic_shapes_are_placed_as_the_primitives_are_built(mitsuba, kind, mirrored):
    """Under a rotated, translated, scaled transform, mirroring or not, a ray fired along the
    outward normal at a point of the primitive's true surface hits that very point with that
    normal, and one at a point just beyond the primitive's extent misses."""
    from crosscheck import to_mitsuba as tm
    from scanline.scene.model import world_from_model

    scale = np.array([1.5, 2.5, 1.5] if kind == "cylinder" else [1.5, 1.0, 3.0])
    if mirrored:
        scale[0] = -scale[0]
    w = world_from_model(scale, np.array([20.0, -35.0, 10.0]), np.array([0.3, -0.2, 0.7]))
    assert (np.linalg.det(w[:3, :3]) < 0) == mirrored
    shapes = tm.analytic_shapes(kind, w)
    assert shapes is not None
    scene = mitsuba.load_dict({"type": "scene", **{f"shape{k}": v for k, v in shapes.items()}})
    rng = np.random.default_rng(8)
    normal_from_model = np.linalg.inv(w[:3, :3]).T
    inside, n_inside, beyond, n_beyond = _surface_samples(kind, rng)
    for p_model, n_model, expect_hit in ((inside, n_inside, True), (beyond, n_beyond, False)):
        p_world = p_model @ w[:3, :3].T + w[:3, 3]
        n_world = n_model @ normal_from_model.T
        n_world /= np.linalg.norm(n_world, axis=1, keepdims=True)
        si = scene.ray_intersect(_ray(mitsuba, p_world + 2.0 * n_world, -n_world))
        valid = np.asarray(si.is_valid())
        if not expect_hit:
            assert not valid.any()
            continue
        assert valid.all()
        np.testing.assert_allclose(np.asarray(si.t), 2.0, atol=1e-5)
        assert (np.einsum("ij,ij->i", _rows(si.n), n_world) > 1 - 1e-6).all()  # outward


def test_a_cylinder_scaled_unevenly_across_its_axis_keeps_the_fine_mesh(mitsuba):
    from crosscheck import to_mitsuba as tm
    from scanline.scene.model import world_from_model

    assert tm.analytic_shapes("cylinder", world_from_model(np.array([1.0, 1.0, 2.0]), np.zeros(3), np.zeros(3))) is None
    assert tm.analytic_shapes("cylinder", world_from_model(np.array([2.0, 1.0, 2.0]), np.zeros(3), np.zeros(3)))
    # mirrored but round: still analytic (placed through a fold of its own symmetry)
    assert tm.analytic_shapes("cylinder", world_from_model(np.array([-2.0, 1.0, 2.0]), np.zeros(3), np.zeros(3)))
