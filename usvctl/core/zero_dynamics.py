"""Equilibria of the zero dynamics (heading and sway) of l-psi on a circle, seed Sec. 3.2 corrected.

With the outputs held (l = l^d, psi = psi^d), vehicle 1 on a circle at speed s1 and rate omega (Eq. 15)
and vehicle 2 turning with it (r2 = omega), the velocity of p seen in vehicle 2's body frame gives

    u2       = s1 cos(delta) - l omega sin(delta + psi)
    v2 + d omega = s1 sin(delta) + l omega cos(delta + psi) = beta1 cos(delta - beta2)     (Eq. 16-17)
    beta1 = sqrt((s1 - l omega sin psi)^2 + (l omega cos psi)^2),
    beta2 = atan2(s1 - l omega sin psi, l omega cos psi)

so the equilibrium is (corrected Eq. 19; the printed one divides by beta1 d and takes the unstable
branch)

    delta_e = beta2 - arccos((omega d + v2) / beta1)

where the steady sway v2 follows from Eq. 1's sway equation with v2' = 0: v2 = -m11 u2 omega / d22. The
branch is the stable one of Eq. 18: d(delta')/d(delta) = beta1 sin(delta - beta2) / d < 0. Because v2
itself depends on delta through u2, the pair is solved in closed form: inserting u2 and v2 gives
A sin(delta) + B cos(delta) = d22 d omega with A, B below.

The same balance holds for any boat whose point p is carried by its outputs, whatever the neighbours:
``steady_heading`` takes the velocity of p through the water, V at course chi, and the rate omega at
which the formation turns. In the boat's frame [u, v + d r] = V [cos g, sin g] with g = chi - theta;
with r = omega and the steady sway v = -m11 u omega / d22 (Eq. 1, v' = 0):

    d22 V sin(g) + m11 omega V cos(g) = d22 d omega

and the stable branch is the one in forward motion, u = V cos(g) > 0 (on the circle that is Eq. 18's
sin(delta - beta2) < 0: delta - beta2 = g - pi/2). ``usvctl check`` judges a boat that ends a maneuver
in a turn against this heading at each moment.
"""

from __future__ import annotations

import math

import numpy as np

from usvctl.core.frames import wrap_pi
from usvctl.core.model import VesselParams


def lpsi_circle_equilibrium(p: VesselParams, d: float, s1: float, omega: float, l: float, psi: float
                            ) -> tuple[float, float, float]:
    """(delta_e, u2, v2) of l-psi behind a leader on a circle; raises ValueError if none exists."""
    a = s1 - l * omega * math.sin(psi)
    b = l * omega * math.cos(psi)
    A = p.d22 * a - p.m11 * omega * b
    B = p.d22 * b + p.m11 * omega * a
    rho = math.hypot(A, B)
    rhs = p.d22 * d * omega
    if rho == 0.0 or abs(rhs) > rho:
        raise ValueError("no steady state: the follower cannot turn with the leader at this offset")
    phi = math.atan2(B, A)
    beta1, beta2 = math.hypot(a, b), math.atan2(a, b)
    for delta in (math.asin(rhs / rho) - phi, math.pi - math.asin(rhs / rho) - phi):
        delta = wrap_pi(delta)
        u2 = s1 * math.cos(delta) - l * omega * math.sin(delta + psi)
        v2 = -p.m11 * u2 * omega / p.d22
        if math.sin(delta - beta2) < 0.0:  # the stable branch of Eq. 18
            check = wrap_pi(beta2 - math.acos(max(-1.0, min(1.0, (omega * d + v2) / beta1))))
            assert abs(wrap_pi(check - delta)) < 1e-9, "Eq. 19 (corrected) disagrees with the closed form"
            return delta, u2, v2
    raise ValueError("no stable steady state of the zero dynamics")


def steady_heading(p: VesselParams, d: float, vpx, vpy, omega):
    """Heading theta_e (rad, CCW from East) at which the zero dynamics rest while the point p moves at
    (vpx, vpy) m/s through the water and the formation turns at omega rad/s (module docstring); arrays
    broadcast. NaN where no steady state exists (p too slow for the turn at this d, or p at rest)."""
    vpx, vpy, omega = np.asarray(vpx, dtype=float), np.asarray(vpy, dtype=float), np.asarray(omega, dtype=float)
    V, chi = np.hypot(vpx, vpy), np.arctan2(vpy, vpx)
    A, B = p.d22 * V, p.m11 * omega * V
    rho, phi = np.hypot(A, B), np.arctan2(B, A)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = p.d22 * d * omega / rho
        s = np.arcsin(ratio)
    g = s - phi                                       # the two roots of sin(g + phi) = ratio
    g = np.where(np.cos(g) > 0.0, g, math.pi - s - phi)   # the one in forward motion
    ok = (rho > 0.0) & (np.abs(ratio) <= 1.0) & (np.cos(g) > 0.0)
    out = np.where(ok, chi - g, math.nan)
    return (out + math.pi) % (2 * math.pi) - math.pi
