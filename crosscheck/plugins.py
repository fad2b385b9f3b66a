"""Mitsuba 3 plugins that evaluate the thesis' illumination model exactly (CONVENTIONS.md).

Four plugins, registered under these type strings by :func:`register`:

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
    background colour where the ray escapes; transparent surfaces are layers it walks through,
    blended with the thesis' ``I_n = (1 - kt_n) R_n + kt_n I_(n-1)``. With one centred sample
    per pixel it is deterministic. With ``shadows`` it traces a shadow ray per light at every
    shading point (the ``exact-shadows`` reference: :func:`_light_transmission`).
``thesis_physical``
    The physical transparency reference (claim 5): closed transparent objects as index-matched
    shells filled with an absorbing, glowing homogeneous medium (Beer-Lambert along the ray,
    no refraction, no reflection at the boundary), opaque surfaces as ``thesis_direct`` shades
    them.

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
    transparency : {"opaque", "linear", "kay-greenberg", "medium"}
        How much light from behind passes (:meth:`eval_null_transmission`): none; ``kt_max``;
        Kay and Greenberg's ``(kt_max - kt_min)(1 - (1 - |Nz|)^kt_power) + kt_min`` with
        ``Nz = N . view_axis`` (the unit shading normal against the camera's view axis, not
        the pixel's ray: CONVENTIONS.md); or, for ``thesis_physical``, ``exp(-sigma)``, the
        transmittance of one world unit of the medium inside a closed shell. Any but
        ``"opaque"`` sets the ``Null`` flag: a layer that light crosses without turning.
    kt_min, kt_max : (3,) float
        Kay-Greenberg's MINT and MAXT (``kt_max`` is the linear ``kt``).
    kt_power : float
        Kay-Greenberg's exponent ``p``.
    view_axis : (3,) float, world space unit vector
        The camera's view axis (from the eye to the centre of interest).
    sigma : (3,) float, per world unit
        ``"medium"``: the absorption coefficient of the medium inside the shell.
    casts_shadows, receives_shadows : bool
        Whether shadow rays see the surface, and whether its own points are ever shadowed
        (both true by default; read by ``thesis_direct`` through :meth:`eval_attribute_1`).

    Attributes (:meth:`eval_attribute`, :meth:`eval_attribute_1`)
    -------------------------------------------------------------
    ``"shadow_kt"`` : (3,) float
        The fraction of a light's flux that passes the surface along a shadow ray whose
        direction is ``si.wi`` (either way): 0 opaque, ``kt_max`` linear, Kay-Greenberg with
        the light as the viewer, ``|Nz|`` replaced by ``|N . L| = |cos_theta(wi)|``
        (CONVENTIONS.md, Shadows).
    ``"casts_shadows"``, ``"receives_shadows"`` : float
        1 or 0.

    References
    ----------
    Kay, D. S., and Greenberg, D. (1979). Transparency for computer synthesized images.
    SIGGRAPH '79, 158-164.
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
        self.transparency = props.get("transparency", "opaque")  # a trace-time branch
        if self.transparency not in TRANSPARENCY:
            raise ValueError(f"thesis_bsdf: expected transparency in {TRANSPARENCY}, got {self.transparency!r}")
        self.kt_max = _opaque_color(props, "kt_max", 0.0)
        self.kt_min = _opaque_color(props, "kt_min", 0.0)
        self.kt_power = _opaque_float(props, "kt_power", 2.0)
        self.view_axis = _opaque_vector(props, "view_axis", (0.0, 0.0, -1.0))
        self.sigma = _opaque_color(props, "sigma", 0.0)
        self.casts_shadows = bool(props.get("casts_shadows", True))
        self.receives_shadows = bool(props.get("receives_shadows", True))
        if self.transparency != "opaque":
            flags |= mi.BSDFFlags.Null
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

    def eval_null_transmission(self, si, active=True):
        """The fraction of the light from behind that passes: ``kt`` (see ``transparency``)."""
        if self.transparency == "opaque":
            return mi.Color3f(0.0)
        if self.transparency == "medium":
            return dr.select(active, dr.exp(-self.sigma), 0.0)
        if self.transparency == "linear":
            return dr.select(active, self.kt_max, 0.0)
        # Kay-Greenberg: the slant of the unit shading normal to the camera's view axis
        cos_view = dr.abs(dr.dot(dr.normalize(si.sh_frame.n), self.view_axis))
        return dr.select(active, self._kay_greenberg(cos_view), 0.0)

    def _kay_greenberg(self, cos_view):
        """``(kt_max - kt_min)(1 - (1 - |cos|)^p) + kt_min``, ``cos_view`` the normal against the viewer."""
        slant = 1.0 - _power(1.0 - dr.minimum(cos_view, 1.0), self.kt_power)
        return (self.kt_max - self.kt_min) * slant + self.kt_min

    def eval_attribute(self, name, si, active=True):
        """``"shadow_kt"``: what passes along a shadow ray of direction ``si.wi`` (class docstring)."""
        if name != "shadow_kt" or self.transparency == "opaque":
            return mi.Color3f(0.0)
        if self.transparency == "medium":
            return dr.select(active, dr.exp(-self.sigma), 0.0)
        if self.transparency == "linear":
            return dr.select(active, self.kt_max, 0.0)
        # Kay-Greenberg with the light as the viewer: |N . L| for this crossing
        cos_light = dr.abs(mi.Frame3f.cos_theta(dr.normalize(si.wi)))
        return dr.select(active, self._kay_greenberg(cos_light), 0.0)

    def eval_attribute_1(self, name, si, active=True):
        """``"casts_shadows"`` or ``"receives_shadows"``: 1 or 0."""
        flag = {"casts_shadows": self.casts_shadows, "receives_shadows": self.receives_shadows}.get(name, False)
        return dr.select(active, mi.Float(1.0 if flag else 0.0), 0.0)

    def has_attribute(self, name, active=True):
        return mi.Bool(name in ("shadow_kt", "casts_shadows", "receives_shadows"))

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
    """``thesis_direct``: the thesis' local model on every layer a ray sees, every light, no shadows.

    The ray walks the surfaces along it, nearest first, as the scanline renderer's layer lists
    hold them (CONVENTIONS.md, Transparency), one intersection per step, up to
    :data:`MAX_PASSES` steps:

    - a back face of a *closed opaque* object (a ``thesis_bsdf`` with neither ``two_sided``
      nor a transparency) is culled, as the scanline renderer culls it: the ray goes on
      (a ray grazing a rim, where float rounding lets it reach a cap's inside past the wall,
      needs one such pass; a camera inside nested closed objects one per object);
    - any other surface is a layer, shaded with its frame oriented towards the viewer when the
      geometric normal faces away (two-sided shading of open objects and of the back faces of
      transparent closed ones; the ambient term likewise): ``R`` is ``bsdf.eval(wi, wo) *
      weight`` summed over every delta light (``thesis_light`` point/spot, Mitsuba's
      ``directional``) plus the shape's ``area`` emitter (``ka * Ia``);
    - layers composite front to back, ``I = sum_n T_n (1 - kt_n) R_n + T I_behind`` with
      ``T_n`` the product of the ``kt`` in front of layer ``n`` and ``kt`` the BSDF's
      deterministic null transmission (:meth:`ThesisBSDF.eval_null_transmission`): the
      thesis' back-to-front ``I_n = (1 - kt_n) R_n + kt_n I_(n-1)`` unrolled. An opaque
      layer (``kt = 0``) ends the walk; so does the background (``background``) where the
      ray escapes, or the bound: a ray still walking after :data:`MAX_PASSES` steps shows
      the background behind its last layer.

    No Russian roulette, no sampling: the light goes straight through (``kt``, not
    Mitsuba's stochastic ``mask``), so one centred sample per pixel is exact.

    With ``shadows`` every layer's shading point traces, per light, the open segment to the
    light (to the edge of the scene against a directional light's direction) and multiplies
    the light's weight by what passes (:func:`_light_transmission`, CONVENTIONS.md, Shadows):
    0 past an opaque caster, ``shadow_kt`` of each transparent surface crossed (in and out of
    a closed object: two factors); surfaces with ``casts_shadows`` false are invisible to it,
    points of a ``receives_shadows`` false surface and lights named in ``unshadowed`` are
    never shadowed. The face the point lies on does not shadow it: the segment starts at
    Mitsuba's ray offset off the point's triangle, on the side of the light.

    Parameters (plugin properties)
    ------------------------------
    background : (3,) float, linear RGB
    max_passes : int
        The bound on the walk (default :data:`MAX_PASSES`); also on the surfaces one shadow
        ray crosses (a shadow ray still crossing past it counts as blocked).
    shadows : bool
        Trace shadow rays (default false: every light reaches every point).
    unshadowed : str
        Comma-separated ids of the emitters (their keys in the scene dict) whose light is never
        shadowed.
    """

    def __init__(self, props: mi.Properties) -> None:
        mi.SamplingIntegrator.__init__(self, props)
        self.background = _opaque_color(props, "background", 0.0)
        self.max_passes = int(props.get("max_passes", MAX_PASSES))
        self.shadows = bool(props.get("shadows", False))  # trace-time: one kernel each way
        self.unshadowed = frozenset(filter(None, str(props.get("unshadowed", "")).split(",")))

    def sample(self, scene, sampler, ray, medium=None, active=True):
        direction = mi.Vector3f(ray.d)
        walk = mi.Ray3f(ray)
        acc, through = mi.Color3f(0.0), mi.Color3f(1.0)
        alive = mi.Bool(active)
        for _ in range(self.max_passes):
            si = scene.ray_intersect(walk, alive)
            escaped = alive & ~si.is_valid()
            acc += dr.select(escaped, through * self.background, 0.0)
            bsdf = si.bsdf(ray)
            flags = bsdf.flags()
            transparent = mi.has_flag(flags, mi.BSDFFlags.Null)
            culled = _culled(si, direction, alive) & ~transparent
            layer = alive & si.is_valid() & ~culled
            radiance = _shade(scene, si, direction, layer, shadows=self._shadow_rule())
            kt = dr.select(layer & transparent, bsdf.eval_null_transmission(si, layer & transparent), 0.0)
            acc += dr.select(layer, through * (1.0 - kt) * radiance, 0.0)
            through = dr.select(layer, through * kt, through)
            alive = culled | (layer & (dr.max(kt) > 0.0))
            if not dr.any(alive)[0]:
                break
            walk = si.spawn_ray(direction)
        # past the bound: what lies behind the last layer is taken as the background
        acc += dr.select(alive, through * self.background, 0.0)
        return acc, active, []

    def _shadow_rule(self):
        """What :func:`_shade` needs to shadow: None without shadows."""
        return (self.unshadowed, self.max_passes) if self.shadows else None

    def aov_names(self):
        return []

    def to_string(self):
        return "ThesisDirect[]"


class ThesisPhysical(mi.SamplingIntegrator):
    """``thesis_physical``: transparent closed objects as absorbing media (claim 5's reference).

    Every surface whose ``thesis_bsdf`` has ``transparency = "medium"`` is the boundary of an
    index-matched shell (equal index of refraction inside and out: the ray goes straight on
    and the boundary reflects nothing) filled with a homogeneous medium of absorption
    ``sigma`` (RGB, per world unit) whose own radiance is ``S``, the shape's ``area`` emitter
    (``ka * Ia``: the glass's colour as ambient light makes it glow). Along the ray, between two
    consecutive surfaces a distance ``l`` apart, radiative transfer in an absorbing and
    emitting medium gives, per RGB channel, with ``sigma`` and ``sigma S`` summed over the
    media the segment lies in (a front face enters one, a back face leaves it; the shapes'
    normals point out):

        I = (1 - exp(-sigma l)) S + exp(-sigma l) I_behind            (Beer-Lambert)

    applied front to back, ``T`` the transmittance so far. So light crossing the object is
    attenuated by ``exp(-sigma L)`` with ``L`` the path length through it, the ray's entry to
    exit distance: real coloured glass, darker where it is thicker. Opaque surfaces are shaded
    and culled as :class:`ThesisDirect` does and end the walk; an escaping ray adds
    ``T * background``. The same bound :data:`MAX_PASSES` applies. The camera must lie
    outside every medium.

    Parameters (plugin properties)
    ------------------------------
    background : (3,) float, linear RGB
    max_passes : int
    """

    def __init__(self, props: mi.Properties) -> None:
        mi.SamplingIntegrator.__init__(self, props)
        self.background = _opaque_color(props, "background", 0.0)
        self.max_passes = int(props.get("max_passes", MAX_PASSES))

    def sample(self, scene, sampler, ray, medium=None, active=True):
        direction = mi.Vector3f(ray.d)
        walk = mi.Ray3f(ray)
        acc, through = mi.Color3f(0.0), mi.Color3f(1.0)
        sigma_in, glow_in = mi.Color3f(0.0), mi.Color3f(0.0)  # sum of sigma, of sigma * S
        alive = mi.Bool(active)
        for _ in range(self.max_passes):
            si = scene.ray_intersect(walk, alive)
            hit = alive & si.is_valid()
            # the segment from the last surface to this one, through the media it lies in
            length = dr.select(hit, si.t, dr.inf)
            inside = dr.max(sigma_in) > 0.0
            tau = dr.select(inside, dr.exp(-sigma_in * length), 1.0)
            source = dr.select(sigma_in > 0.0, glow_in / dr.maximum(sigma_in, 1e-30), 0.0)
            acc += dr.select(alive, through * (1.0 - tau) * source, 0.0)
            through = dr.select(alive, through * tau, through)
            acc += dr.select(alive & ~si.is_valid(), through * self.background, 0.0)
            bsdf = si.bsdf(ray)
            boundary = hit & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Null)
            # the medium's sigma from its unit-length transmittance exp(-sigma)
            unit = bsdf.eval_null_transmission(si, boundary)
            sigma = dr.select(boundary, -dr.log(dr.maximum(unit, 1e-30)), 0.0)
            glow = sigma * si.emitter(scene, boundary).eval(_head_on(si), boundary)
            leaving = dr.dot(si.n, direction) > 0.0
            sign = dr.select(leaving, -1.0, 1.0)
            sigma_in = dr.maximum(sigma_in + sign * sigma, 0.0)
            glow_in = dr.maximum(glow_in + sign * glow, 0.0)
            culled = _culled(si, direction, hit) & ~boundary
            opaque = hit & ~boundary & ~culled
            acc += dr.select(opaque, through * _shade(scene, si, direction, opaque), 0.0)
            alive = boundary | culled
            if not dr.any(alive)[0]:
                break
            walk = si.spawn_ray(direction)
        acc += dr.select(alive, through * self.background, 0.0)
        return acc, active, []

    def aov_names(self):
        return []

    def to_string(self):
        return "ThesisPhysical[]"


#: The bound on the surfaces one camera ray walks through (see ThesisDirect): the deepest
#: shipped scene holds 33 (technique/quad-stack-32: 32 layers over the backdrop); culled back
#: faces of closed opaque objects count too (a grazing ray, a camera inside nested objects).
MAX_PASSES = 64
#: The transparency models of ``thesis_bsdf`` (see :class:`ThesisBSDF`).
TRANSPARENCY = ("opaque", "linear", "kay-greenberg", "medium")


def _head_on(si):
    """``si`` seen along its normal: the ambient term, the same on both sides."""
    ambient_si = mi.SurfaceInteraction3f(si)
    ambient_si.wi = mi.Vector3f(0.0, 0.0, 1.0)
    return ambient_si


def _shade(scene, si, direction, active, *, shadows=None):
    """The local model at ``si`` for a viewer back along ``direction``: every delta light and
    the ambient emitter, the frame turned towards the viewer (two-sided shading).

    ``shadows``: None (no shadow rays), or ``(unshadowed emitter ids, max crossings)``: each
    light's weight times :func:`_light_transmission` unless the light is unshadowed or the
    surface does not receive shadows.

    Modifies ``si``'s shading frame and ``wi``.
    """
    to_viewer = -direction
    # orient the shading frame towards the viewer (by the geometric normal, like the
    # scanline renderer's back-face test), then express the view direction in it
    facing = dr.select(dr.dot(si.n, to_viewer) >= 0.0, 1.0, -1.0)
    si.sh_frame = mi.Frame3f(si.sh_frame.n * facing)
    si.wi = si.to_local(to_viewer)
    bsdf = si.bsdf()
    ctx = mi.BSDFContext()
    result = mi.Color3f(0.0)
    receives = active
    if shadows is not None:
        receives = active & (bsdf.eval_attribute_1("receives_shadows", si, active) > 0.5)
    for emitter in scene.emitters():
        if not mi.has_flag(emitter.flags(), mi.EmitterFlags.Delta):
            continue
        ds, weight = emitter.sample_direction(si, mi.Point2f(0.5, 0.5), active)
        f = bsdf.eval(ctx, si, si.to_local(ds.d), active)
        if shadows is not None and emitter.id() not in shadows[0]:
            lit = receives & (dr.max(f * weight) > 0.0)  # no shadow ray where the light adds nothing
            weight = weight * dr.select(lit, _light_transmission(scene, si, ds, lit, shadows[1]), 1.0)
        result += f * weight
    result += si.emitter(scene, active).eval(_head_on(si), active)
    return dr.select(active, result, 0.0)


def _light_transmission(scene, si, ds, active, max_crossings: int):
    """What passes along the open segment from ``si`` to the light of ``ds``: (3,) per lane.

    The segment starts at Mitsuba's offset off ``si``'s triangle towards the light (the face
    the point lies on does not shadow it) and ends just short of ``ds.p`` (the light, or for a
    directional light a point beyond the scene's bounding sphere). Each surface it meets that
    casts shadows multiplies it by its ``shadow_kt`` (0 opaque); surfaces that do not cast are
    crossed unchanged; past ``max_crossings`` surfaces it counts as blocked.
    """
    through = mi.Color3f(1.0)
    ray = si.spawn_ray_to(ds.p)
    alive = mi.Bool(active)
    for _ in range(max_crossings):
        hit = scene.ray_intersect(ray, alive)
        crossing = alive & hit.is_valid()
        bsdf = hit.bsdf()
        casts = crossing & (bsdf.eval_attribute_1("casts_shadows", hit, crossing) > 0.5)
        through = dr.select(casts, through * bsdf.eval_attribute("shadow_kt", hit, casts), through)
        alive = crossing & (dr.max(through) > 0.0)
        if not dr.any(alive)[0]:
            return through
        ray = hit.spawn_ray_to(ds.p)
    return dr.select(alive, 0.0, through)


def _culled(si, direction, active):
    """Lanes whose hit is the back face of a closed object (its BSDF is not two-sided)."""
    closed = ~mi.has_flag(si.bsdf().flags(), mi.BSDFFlags.BackSide)
    return active & si.is_valid() & closed & (dr.dot(si.n, direction) > 0.0)


def register() -> None:
    """Set the ``llvm_ad_rgb`` variant and register the four plugins (idempotent)."""
    if mi.variant() != VARIANT:
        mi.set_variant(VARIANT)
    if VARIANT in _registered:
        return
    mi.register_bsdf("thesis_bsdf", lambda props: ThesisBSDF(props))
    mi.register_emitter("thesis_light", lambda props: ThesisLight(props))
    mi.register_integrator("thesis_direct", lambda props: ThesisDirect(props))
    mi.register_integrator("thesis_physical", lambda props: ThesisPhysical(props))
    _registered.add(VARIANT)
