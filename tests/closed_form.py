"""Closed-form pre-images of the planar 3R arm, independent of the solver's tracing.

Parametrise by the absolute angle phi of the last link: the wrist is w = x - l3 (cos phi, sin phi);
the 2R arm (l1, l2) reaches w with theta2 = +-acos(c2), c2 = (|w|^2 - l1^2 - l2^2) / (2 l1 l2),
theta1 = atan2(w) - atan2(l2 sin theta2, l1 + l2 cos theta2), theta3 = phi - theta1 - theta2.
"""

from __future__ import annotations

import numpy as np


def branch(links, x, phi, sign):
    l1, l2, l3 = links
    w = np.asarray(x, float)[None, :] - l3 * np.stack([np.cos(phi), np.sin(phi)], axis=1)
    c2 = (np.sum(w * w, axis=1) - l1**2 - l2**2) / (2 * l1 * l2)
    t2 = sign * np.arccos(np.clip(c2, -1, 1))
    t1 = np.arctan2(w[:, 1], w[:, 0]) - np.arctan2(l2 * np.sin(t2), l1 + l2 * np.cos(t2))
    t3 = phi - t1 - t2
    return np.stack([t1, t2, t3], axis=1), c2


def valid_arcs(links, x, n=20001):
    """phi intervals where the wrist is reachable: (lo, hi) pairs, or [(0, 2 pi)] with a flag full."""
    l1, l2, l3 = links
    phi = np.linspace(0, 2 * np.pi, n)
    # the wrist w = x - l3 (cos phi, sin phi): |w|^2 = |x|^2 + l3^2 - 2 l3 (x . (cos phi, sin phi))
    w2 = x[0] ** 2 + x[1] ** 2 + l3**2 - 2 * l3 * (x[0] * np.cos(phi) + x[1] * np.sin(phi))
    ok = np.abs((w2 - l1**2 - l2**2) / (2 * l1 * l2)) <= 1
    if ok.all():
        return [], True
    # the valid set is one arc for the 3R arm (|w| <= l1 + l2 fails on one arc)
    ang = np.arctan2(x[1], x[0])
    # |w|^2 = |x|^2 + l3^2 - 2 l3 |x| cos(phi - ang) <= (l1 + l2)^2
    rho = np.hypot(*x)
    c = (rho**2 + l3**2 - (l1 + l2) ** 2) / (2 * l3 * rho)
    half = np.arccos(np.clip(c, -1, 1))
    return [(ang - half, ang + half)], False


def unwrap_length(q):
    d = np.diff(q, axis=0)
    d = (d + np.pi) % (2 * np.pi) - np.pi
    return float(np.linalg.norm(d, axis=1).sum())


def preimage(links, x, n=200001):
    """Dense closed-form samples per component, and the total length in degrees.

    Components: 2 closed branches when every phi is valid, else one closed curve made of both
    branches over the valid arc (parametrised by phi = mid + half sin(s), smooth at the ends).
    """
    arcs, full = valid_arcs(links, x)
    if full:
        phi = np.linspace(0, 2 * np.pi, n)
        comps = [branch(links, x, phi, s)[0] for s in (1, -1)]
    else:
        (lo, hi), = arcs
        mid, half = (lo + hi) / 2, (hi - lo) / 2
        s = np.linspace(-np.pi / 2, np.pi / 2, n)
        phi = mid + half * np.sin(s)
        up = branch(links, x, phi, 1)[0]
        down = branch(links, x, phi, -1)[0]
        comps = [np.concatenate([up, down[::-1]])]
    lengths = [np.degrees(unwrap_length(c)) for c in comps]
    return comps, lengths
