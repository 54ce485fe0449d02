"""EDEM's Hertz-Mindlin (no slip) contact law with the standard rolling-friction model.

Each part is a separate ``@wp.func`` written like its formula; :func:`hertz_mindlin` composes
them in the fixed order normal -> tangential -> rolling. All device math is float32, SI units.

Conventions for one contact between a and b: ``n`` is the unit normal pointing from b to a,
``overlap`` dn > 0 (m), ``v_rel`` the velocity of a's material point at the contact relative to b's
(m/s), ``r_star`` R* (m), ``m_star`` m* (kg), ``e_star`` E* and ``g_star`` G* (Pa), ``beta`` the damping
ratio ln e / sqrt(ln^2 e + pi^2) (<= 0). Forces are those acting on a (N).
"""

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False})

__all__ = ["hertz_mindlin", "hertz_normal", "mindlin_tangential", "rolling_moment"]

SQRT_5_6 = wp.constant(0.9128709291752769)


@wp.func
def hertz_normal(overlap: float, vn: float, e_star: float, r_star: float, m_star: float, beta: float):
    """Normal force on a along n (N, positive pushes a away from b) and the normal stiffness Sn (N/m).

    Fn = 4/3 E* sqrt(R*) dn^1.5 + 2 sqrt(5/6) beta sqrt(Sn m*) vn, Sn = 2 E* sqrt(R* dn),
    vn = v_rel . n. With beta <= 0 the damping term opposes the normal relative velocity. It is not
    clipped at zero, as in EDEM, so that the restitution of an isolated impact equals e exactly.
    """
    sn = 2.0 * e_star * wp.sqrt(r_star * overlap)
    f_elastic = 4.0 / 3.0 * e_star * wp.sqrt(r_star) * overlap * wp.sqrt(overlap)
    f_damping = 2.0 * SQRT_5_6 * beta * wp.sqrt(sn * m_star) * vn
    return f_elastic + f_damping, sn


@wp.func
def mindlin_tangential(
    spring_old: wp.vec3, n: wp.vec3, vt: wp.vec3, dt: float, overlap: float, g_star: float, r_star: float,
    m_star: float, beta: float, mu_s: float, fn: float,
):
    """Tangential force on a (N) and the updated tangential displacement (m).

    The stored displacement is rotated into the current tangent plane (its length kept), then
    advanced by vt dt. Ft = -St dt_disp + 2 sqrt(5/6) beta sqrt(St m*) vt with St = 8 G* sqrt(R* dn).
    If |Ft| > mu_s max(Fn, 0) the force is scaled back to the Coulomb limit and the spring is reset
    so that it alone carries that force (sliding).
    """
    s = spring_old - n * wp.dot(spring_old, n)
    len_old = wp.length(spring_old)
    len_new = wp.length(s)
    if len_new > 0.0:
        s = s * (len_old / len_new)
    s = s + vt * dt
    st = 8.0 * g_star * wp.sqrt(r_star * overlap)
    ft = -st * s + 2.0 * SQRT_5_6 * beta * wp.sqrt(st * m_star) * vt
    limit = mu_s * wp.max(fn, 0.0)
    ft_len = wp.length(ft)
    if ft_len > limit:
        if ft_len > 0.0:
            ft = ft * (limit / ft_len)
        s = -ft / st
    return ft, s


@wp.func
def rolling_moment(mu_r: float, fn: float, arm: float):
    """Magnitude of EDEM's standard rolling-friction torque, mu_r max(Fn, 0) R_i (N m).

    R_i is the distance from the contact point to the body's centre of mass. The torque acts
    against the body's angular velocity; its direction and the no-reversal limit are applied where
    the body is integrated (``kernels_bodies.integrate_bodies``).
    """
    return mu_r * wp.max(fn, 0.0) * arm


@wp.func
def hertz_mindlin(
    n: wp.vec3, overlap: float, v_rel: wp.vec3, spring_old: wp.vec3, dt: float, e_star: float, g_star: float,
    r_star: float, m_star: float, beta: float, mu_s: float,
):
    """Total contact force on a (N), the new tangential displacement (m) and the normal force Fn (N)."""
    vn = wp.dot(v_rel, n)
    fn, sn = hertz_normal(overlap, vn, e_star, r_star, m_star, beta)
    vt = v_rel - n * vn
    ft, spring = mindlin_tangential(spring_old, n, vt, dt, overlap, g_star, r_star, m_star, beta, mu_s, fn)
    return n * fn + ft, spring, fn
