"""Mitsuba 3 plugins that evaluate the thesis' illumination model exactly (CONVENTIONS.md).

Three plugins, registered under these type strings by :func:`register`:

``thesis_bsdf``
    The local model's reflection part, ``kd * max(N.L, 0) + ks * spec^n`` (only where
    ``N.L > 0``), with ``spec`` the Blinn ``max(N.H, 0)`` or the Phong ``max(R.V, 0)``. No ``1/pi``,
    no Fresnel, no energy conservation: it is the thesis' empirical model, not a physical BSDF.
    It never tests ``N.V``: the model lights a point whatever the viewer's side of its
    interpolated normal.
``thesis_light``
    A point light or spot: weight ``I * att(d) * spot(gamma) * flaps(p)`` with
    ``att = 1 / (c0 + c1 d + c2 d^2)``, the Phong spot ``max(cos gamma, 0)^c``, Warn's cone and
    Warn's flaps. Mitsuba's own ``point`` (``I/d^2``) and ``spot`` (linear falloff in angle)
    cannot express these.
``thesis_direct``
    An integrator that loops over every delta light (no light sampling, no noise), adds the
    ambient term ``ka * Ia`` (read from an ``area`` emitter on each shape) and returns the
    background colour where the ray escapes. With one centred sample per pixel it is
    deterministic.

Every per-scene number is held as an *opaque* Dr.Jit value so that kernels are reused
between scenes instead of being recompiled with the numbers baked in as literals.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from scanline.scene import NO_CUTOFF

VARIANT = "llvm_ad_rgb"
# The plugin classes below derive from the classes of the active variant: set it first.
mi.set_variant(VARIANT)
_registered: set[str] = set()


def _opaque_color(props: mi.Properties, name: str, default) -> mi.Color3f:
    value = props.get(name, default)
    if isinstance(value, int | float):
        value = (float(value),) * 3
    return mi.Color3f(*[dr.opaque(mi.Float, float(v)) for v in value])


def _opaque_float(props: mi.Properties, name: str, default: float) -> mi.Float:
    return dr.opaque(mi.Float, float(props.get(name, default)))


def _opaque_vector(props: mi.Properties, name: str, default) -> mi.Vector3f:
    value = props.get(name, default)
    return mi.Vector3f(*[dr.opaque(mi.Float, float(v)) for v in value])


def _power(base, exponent):
    """``base^exponent`` for ``base >= 0`` with ``0^0 = 1`` (the convention of ``x**0``)."""
    safe = dr.maximum(base, 1e-30)
    value = dr.exp2(exponent * dr.log2(safe))
    return dr.select(base > 0.0, value, dr.select(exponent == 0.0, 1.0, 0.0))


class ThesisBSDF(mi.BSDF):
    """``thesis_bsdf``: the reflection terms of the thesis' local model.

    Parameters (plugin properties)
    ------------------------------
    kd, ks : (3,) float, linear RGB
    n : float
        The highlight exponent.
    specular : {"blinn", "phong"}
        The half-way (``N.H``) or mirror (``R.V``) form of the highlight.
    two_sided : bool
        Informational flag (``BackSide`` in :meth:`flags`); the integrator orients the frame.
    """

    def __init__(self, props: mi.Properties) -> None:
        mi.BSDF.__init__(self, props)
        self.kd = _opaque_color(props, "kd", 0.7)
        self.ks = _opaque_color(props, "ks", 0.0)
        self.n = _opaque_float(props, "n", 10.0)
        specular = props.get("specular", "blinn")
        if specular not in ("blinn", "phong"):
            raise ValueError(f"thesis_bsdf: expected specular 'blinn' or 'phong', got {specular!r}")
        self.phong = specular == "phong"  # a trace-time branch: one kernel per form
        flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        if props.get("two_sided", False):
            flags |= mi.BSDFFlags.BackSide
        # a smooth reflection flag is required, or Mitsuba's integrators never sample lights
        self.m_components = [flags]
        self.m_flags = flags

    def eval(self, ctx, si, wo, active=True):
        """``kd cos(beta) + ks spec^n`` with ``wo`` (to the light) and ``si.wi`` (to the viewer)."""
        cos_beta = mi.Frame3f.cos_theta(wo)
        lit = active & (cos_beta > 0.0)
        if self.phong:
            mirror = mi.Vector3f(-wo.x, -wo.y, wo.z)  # L reflected about N (local z)
            spec = dr.maximum(dr.dot(mirror, si.wi), 0.0)
        else:
            half = dr.normalize(si.wi + wo)
            spec = dr.maximum(half.z, 0.0)
        value = self.kd * cos_beta + self.ks * _power(spec, self.n)
        return dr.select(lit, value, 0.0)

    def pdf(self, ctx, si, wo, active=True):
        return dr.select(active, mi.warp.square_to_cosine_hemisphere_pdf(wo), 0.0)

    def eval_pdf(self, ctx, si, wo, active=True):
        return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

    def sample(self, ctx, si, sample1, sample2, active=True):
        # Only needed by the interface: thesis_direct never samples the BSDF.
        bs = dr.zeros(mi.BSDFSample3f)
        bs.wo = mi.warp.square_to_cosine_hemisphere(sample2)
        bs.pdf = mi.warp.square_to_cosine_hemisphere_pdf(bs.wo)
        bs.eta = 1.0
        bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
        bs.sampled_component = 0
        value = self.eval(ctx, si, bs.wo, active) / dr.maximum(bs.pdf, 1e-12)
        return bs, dr.select(active & (bs.pdf > 0.0), value, 0.0)

    def traverse(self, callback):
        callback.put("kd", self.kd, mi.ParamFlags.NonDifferentiable)
        callback.put("ks", self.ks, mi.ParamFlags.NonDifferentiable)
        callback.put("n", self.n, mi.ParamFlags.NonDifferentiable)

    def parameters_changed(self, keys):
        pass

    def to_string(self):
        return "ThesisBSDF[]"


class ThesisLight(mi.Emitter):
    """``thesis_light``: the thesis' point light and spot (a delta position light).

    Parameters (plugin properties)
    ------------------------------
    position : (3,) float, world space
    intensity : (3,) float, linear RGB
    attenuation : (3,) float
        ``c0, c1, c2`` of ``att = 1 / (c0 + c1 d + c2 d^2)``.
    axis : (3,) float, world space unit vector
        The spot axis (where the spot points); ignored when ``spot`` is false.
    spot : bool
        Apply the spot factors below.
    exponent : float
        Phong spot ``c`` in ``max(cos gamma, 0)^c`` (0: no Phong falloff).
    cos_cutoff : float
        Cosine of Warn's cone half-angle; ``scanline.scene.NO_CUTOFF`` (below -1) means no cone.
    flaps_min, flaps_max : (3,) float, world space
        Warn's flaps; the light does nothing outside ``flaps_min <= p <= flaps_max``.
    """

    def __init__(self, props: mi.Properties) -> None:
        mi.Emitter.__init__(self, props)
        self.position = _opaque_vector(props, "position", (0.0, 0.0, 0.0))
        self.intensity = _opaque_color(props, "intensity", 1.0)
        c = props.get("attenuation", (0.0, 1.0, 0.0))
        self.c0 = dr.opaque(mi.Float, float(c[0]))
        self.c1 = dr.opaque(mi.Float, float(c[1]))
        self.c2 = dr.opaque(mi.Float, float(c[2]))
        self.is_spot = bool(props.get("spot", False))  # trace-time: point and spot kernels
        self.axis = _opaque_vector(props, "axis", (0.0, 0.0, -1.0))
        self.exponent = _opaque_float(props, "exponent", 0.0)
        self.cos_cutoff = _opaque_float(props, "cos_cutoff", NO_CUTOFF)
        self.flaps_min = _opaque_vector(props, "flaps_min", (-dr.inf, -dr.inf, -dr.inf))
        self.flaps_max = _opaque_vector(props, "flaps_max", (dr.inf, dr.inf, dr.inf))
        self.m_flags = mi.EmitterFlags.DeltaPosition
        self.m_needs_sample_2 = False
        self.m_needs_sample_3 = False

    def weight_at(self, p, active=True):
        """``(unit direction to the light, distance, I * att * spot * flaps)`` at points ``p``."""
        to_light = self.position - p
        dist = dr.norm(to_light)
        direction = to_light / dist
        weight = self.intensity / (self.c0 + dist * (self.c1 + dist * self.c2))
        if self.is_spot:
            cos_gamma = -dr.dot(direction, self.axis)
            factor = dr.select(self.exponent > 0.0, _power(dr.maximum(cos_gamma, 0.0), self.exponent), 1.0)
            factor = dr.select(cos_gamma >= self.cos_cutoff, factor, 0.0)
            inside = (
                (p.x >= self.flaps_min.x) & (p.x <= self.flaps_max.x)
                & (p.y >= self.flaps_min.y) & (p.y <= self.flaps_max.y)
                & (p.z >= self.flaps_min.z) & (p.z <= self.flaps_max.z)
            )  # fmt: skip
            weight = weight * dr.select(inside, factor, 0.0)
        return direction, dist, dr.select(active, weight, 0.0)

    def sample_direction(self, it, sample, active=True):
        direction, dist, weight = self.weight_at(it.p, active)
        ds = dr.zeros(mi.DirectionSample3f)
        ds.p = mi.Point3f(self.position)
        ds.n = mi.Normal3f(0.0, 0.0, 0.0)
        ds.time = it.time
        ds.pdf = 1.0
        ds.delta = True
        ds.d = direction
        ds.dist = dist
        ds.emitter = mi.EmitterPtr(self)
        return ds, weight

    def pdf_direction(self, it, ds, active=True):
        return mi.Float(0.0)

    def eval_direction(self, it, ds, active=True):
        return self.weight_at(it.p, active)[2]

    def eval(self, si, active=True):
        return mi.Color3f(0.0)

    def sample_position(self, time, sample, active=True):
        ps = dr.zeros(mi.PositionSample3f)
        ps.p = mi.Point3f(self.position)
        ps.pdf = 1.0
        ps.delta = True
        ps.time = time
        return ps, mi.Float(1.0)

    def pdf_position(self, ps, active=True):
        return mi.Float(0.0)

    def sample_ray(self, time, sample1, sample2, sample3, active=True):
        ray = mi.Ray3f(mi.Point3f(self.position), mi.warp.square_to_uniform_sphere(sample3), time)
        return ray, mi.Color3f(self.intensity) * 4.0 * dr.pi

    def sample_wavelengths(self, si, sample, active=True):
        return mi.Color3f(0.0), mi.Color3f(1.0)

    def bbox(self):
        p = mi.ScalarPoint3f(*[float(v[0]) for v in self.position])
        return mi.ScalarBoundingBox3f(p, p)

    def traverse(self, callback):
        callback.put("intensity", self.intensity, mi.ParamFlags.NonDifferentiable)

    def parameters_changed(self, keys):
        pass

    def to_string(self):
        return "ThesisLight[]"


class ThesisDirect(mi.SamplingIntegrator):
    """``thesis_direct``: the thesis' local model at the first hit, every light, no shadows.

    Back faces of *closed* objects (a ``thesis_bsdf`` without ``two_sided``) are culled, as
    the scanline renderer culls them: a hit whose geometric normal faces away from the viewer
    is passed through and the ray goes on, up to :data:`CULL_PASSES` times (a ray grazing a
    rim, where float rounding lets it reach a cap's inside past the wall, needs one; a camera
    inside nested closed objects one per object); a ray still on a culled face after them
    shows the background. At the first surface seen, the shading frame is oriented towards
    the viewer when the geometric normal faces away (two-sided shading of open objects; the
    ambient term likewise). Every delta light (``thesis_light`` point/spot, Mitsuba's
    ``directional``) adds ``bsdf.eval(wi, wo) * weight``; each shape's ``area`` emitter adds
    ``ka * Ia``. Escaping rays return ``background``.

    Parameters (plugin properties)
    ------------------------------
    background : (3,) float, linear RGB
    """

    def __init__(self, props: mi.Properties) -> None:
        mi.SamplingIntegrator.__init__(self, props)
        self.background = _opaque_color(props, "background", 0.0)

    def sample(self, scene, sampler, ray, medium=None, active=True):
        to_viewer = -mi.Vector3f(ray.d)
        si = scene.ray_intersect(mi.Ray3f(ray), active)
        culled = _culled(si, ray, active)
        for _ in range(CULL_PASSES):
            behind = scene.ray_intersect(si.spawn_ray(mi.Vector3f(ray.d)), culled)
            si = dr.select(culled, behind, si)
            culled = _culled(si, ray, culled)
        hit = active & si.is_valid() & ~culled
        # orient the shading frame towards the viewer (by the geometric normal, like the
        # scanline renderer's back-face test), then express the view direction in it
        facing = dr.select(dr.dot(si.n, to_viewer) >= 0.0, 1.0, -1.0)
        si.sh_frame = mi.Frame3f(si.sh_frame.n * facing)
        si.wi = si.to_local(to_viewer)
        bsdf = si.bsdf(ray)
        ctx = mi.BSDFContext()
        result = mi.Color3f(0.0)
        for emitter in scene.emitters():
            if not mi.has_flag(emitter.flags(), mi.EmitterFlags.Delta):
                continue
            ds, weight = emitter.sample_direction(si, mi.Point2f(0.5, 0.5), hit)
            f = bsdf.eval(ctx, si, si.to_local(ds.d), hit)
            result += f * weight
        # ambient: the shape's area emitter, evaluated as seen head-on (both sides alike)
        ambient_si = mi.SurfaceInteraction3f(si)
        ambient_si.wi = mi.Vector3f(0.0, 0.0, 1.0)
        result += si.emitter(scene, hit).eval(ambient_si, hit)
        result = dr.select(hit, result, self.background)
        return result, hit, []

    def aov_names(self):
        return []

    def to_string(self):
        return "ThesisDirect[]"


#: Culled back faces of closed objects one camera ray may pass through (see ThesisDirect).
CULL_PASSES = 4


def _culled(si, ray, active):
    """Lanes whose hit is the back face of a closed object (its BSDF is not two-sided)."""
    closed = ~mi.has_flag(si.bsdf(ray).flags(), mi.BSDFFlags.BackSide)
    return active & si.is_valid() & closed & (dr.dot(si.n, mi.Vector3f(ray.d)) > 0.0)


def register() -> None:
    """Set the ``llvm_ad_rgb`` variant and register the three plugins (idempotent)."""
    if mi.variant() != VARIANT:
        mi.set_variant(VARIANT)
    if VARIANT in _registered:
        return
    mi.register_bsdf("thesis_bsdf", lambda props: ThesisBSDF(props))
    mi.register_emitter("thesis_light", lambda props: ThesisLight(props))
    mi.register_integrator("thesis_direct", lambda props: ThesisDirect(props))
    _registered.add(VARIANT)
