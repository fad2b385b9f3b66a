"""The microfacet integrals Mitsuba's ``roughplastic`` scales its diffuse layer by, in NumPy.

Mitsuba's rough plastic (``src/bsdfs/roughplastic.cpp``) divides the diffuse reflectance by
``1 - R_int`` and multiplies it by ``t_i t_o / eta^2``, where ``t`` is the energy the rough
interface transmits from outside (``eval_transmittance``) and ``R_int`` the diffuse reflectance
of its inside (``2 * mean(eval_reflectance(mu, 1/eta) * mu)`` over 64 ``mu`` from 0 to 1,
``microfacet.h``). Both are single-scattering microfacet albedos; with the roughness they fall
below the smooth Fresnel values (``alpha = 0.3``, GGX, ``eta = 1.49``: ``R_int`` 0.41 against the
smooth 0.59), so a rough plastic's diffuse colour is darker than a smooth one's of the same
``diffuse_reflectance``. :func:`rough_reflectance` and :func:`rough_transmittance` integrate
over the microfacet normals visible from ``wi`` (``D_wi(m) = G1(wi, m) max(0, wi.m) D(m) /
cos(theta_i)``) by Gauss-Legendre quadrature, as Mitsuba does by sampling them; the tests
check them against Mitsuba's ``mi.eval_reflectance``.
"""

from __future__ import annotations

import functools
import math

import numpy as np

ROUGH_RESOLUTION = 64  # Mitsuba's MI_ROUGH_TRANSMITTANCE_RES: the mu nodes of R_int
_THETA_NODES, _PHI_NODES = 96, 48  # within 0.006 of Mitsuba's own quadrature (alpha up to 1)


def fresnel(cos_i: np.ndarray, eta: float) -> tuple[np.ndarray, np.ndarray]:
    """Unpolarised Fresnel reflectance and ``|cos(theta_t)|`` for ``cos_i >= 0`` (1 beyond the critical angle)."""
    cos_t2 = 1.0 - (1.0 - cos_i * cos_i) / (eta * eta)
    cos_t = np.sqrt(np.maximum(cos_t2, 0.0))
    a_s = (cos_i - eta * cos_t) / np.maximum(cos_i + eta * cos_t, 1e-300)
    a_p = (cos_t - eta * cos_i) / np.maximum(cos_t + eta * cos_i, 1e-300)
    r = 0.5 * (a_s * a_s + a_p * a_p)
    return np.where(cos_t2 <= 0.0, 1.0, r), cos_t


def distribution(m_z: np.ndarray, alpha: float, kind: str) -> np.ndarray:
    """``D(m)``: Beckmann or GGX, isotropic, normalised so that ``int D cos(theta_m) dm = 1``."""
    cos2 = m_z * m_z
    tan2 = (1.0 - cos2) / cos2
    if kind == "beckmann":
        return np.exp(-tan2 / (alpha * alpha)) / (math.pi * alpha * alpha * cos2 * cos2)
    return 1.0 / (math.pi * alpha * alpha * cos2 * cos2 * (1.0 + tan2 / (alpha * alpha)) ** 2)


def smith_g1(v: np.ndarray, m: np.ndarray, alpha: float, kind: str) -> np.ndarray:
    """Smith's masking of direction ``v`` (..., 3) by facets ``m`` (..., 3): Mitsuba's ``smith_g1``."""
    xy2 = alpha * alpha * (v[..., 0] ** 2 + v[..., 1] ** 2)
    tan_alpha2 = xy2 / np.maximum(v[..., 2] ** 2, 1e-300)
    if kind == "beckmann":
        a = 1.0 / np.sqrt(np.maximum(tan_alpha2, 1e-300))
        g = np.where(a >= 1.6, 1.0, (3.535 * a + 2.181 * a * a) / (1.0 + 2.276 * a + 2.577 * a * a))
    else:
        g = 2.0 / (1.0 + np.sqrt(1.0 + tan_alpha2))
    g = np.where(xy2 == 0.0, 1.0, g)
    return np.where(np.sum(v * m, axis=-1) * v[..., 2] <= 0.0, 0.0, g)


def _visible_normals(mu: np.ndarray, alpha: float, kind: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The quadrature of the normals visible from each ``cos(theta_i)`` in ``mu`` (K,).

    Returns ``wi`` (K, 3), the facet normals ``m`` (N, 3) and their weights ``D_wi(m) dm`` (K, N).
    """
    mu = np.maximum(np.atleast_1d(np.asarray(mu, dtype=np.float64)), 1e-6)
    wi = np.stack([np.sqrt(np.maximum(1.0 - mu * mu, 0.0)), np.zeros_like(mu), mu], axis=-1)
    x, w = np.polynomial.legendre.leggauss(_THETA_NODES)
    s = 0.5 * (x + 1.0)  # (0, 1), spread so that theta_m = atan(alpha tan(s pi / 2)) packs nodes near the peak
    t = np.tan(0.5 * math.pi * s)
    theta = np.arctan(alpha * t)
    dtheta = 0.5 * w * alpha * 0.5 * math.pi / np.cos(0.5 * math.pi * s) ** 2 / (1.0 + (alpha * t) ** 2)
    phi = (np.arange(_PHI_NODES) + 0.5) * (2.0 * math.pi / _PHI_NODES)
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    m = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], axis=-1).reshape(-1, 3)
    dm = (np.sin(th) * dtheta[:, None] * (2.0 * math.pi / _PHI_NODES)).ravel()
    wi_m = wi @ m.T  # (K, N)
    g1 = smith_g1(
        np.broadcast_to(wi[:, None, :], (len(mu), len(m), 3)), np.broadcast_to(m, (len(mu), len(m), 3)), alpha, kind
    )
    weight = g1 * np.maximum(wi_m, 0.0) * (distribution(m[:, 2], alpha, kind) * dm) / mu[:, None]
    return wi, m, weight


def rough_reflectance(mu, eta: float, alpha: float, kind: str) -> np.ndarray:
    """Albedo of the rough interface's reflection from each ``cos(theta_i)`` in ``mu``.

    Mitsuba's ``eval_reflectance``; (K,) float64.
    """
    wi, m, weight = _visible_normals(mu, alpha, kind)
    wi_m = wi @ m.T
    wo = 2.0 * wi_m[..., None] * m - wi[:, None, :]
    f, _ = fresnel(np.maximum(wi_m, 0.0), eta)
    g = np.where(wo[..., 2] <= 0.0, 0.0, smith_g1(wo, np.broadcast_to(m, wo.shape), alpha, kind))
    return np.sum(weight * f * g, axis=-1)


def rough_transmittance(mu, eta: float, alpha: float, kind: str) -> np.ndarray:
    """Energy the rough interface passes from each ``cos(theta_i)`` in ``mu``.

    Mitsuba's ``eval_transmittance``; (K,) float64.
    """
    wi, m, weight = _visible_normals(mu, alpha, kind)
    wi_m = wi @ m.T
    f, cos_t = fresnel(np.maximum(wi_m, 0.0), eta)
    wo = -wi[:, None, :] / eta + (wi_m / eta - cos_t)[..., None] * m  # refracted into the other medium
    g = np.where(wo[..., 2] * wi[:, None, 2] >= 0.0, 0.0, smith_g1(wo, np.broadcast_to(m, wo.shape), alpha, kind))
    return np.sum(weight * (1.0 - f) * g, axis=-1)


@functools.lru_cache(maxsize=256)
def rough_internal_reflectance(eta: float, alpha: float, kind: str) -> float:
    """``R_int``: the inside's diffuse reflectance, ``2 * mean(reflectance(mu, 1/eta) * mu)`` (Mitsuba's nodes)."""
    mu = np.maximum(np.linspace(0.0, 1.0, ROUGH_RESOLUTION), 1e-6)
    return 2.0 * float(np.mean(rough_reflectance(mu, 1.0 / eta, alpha, kind) * mu))
