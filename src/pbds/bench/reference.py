"""Plain NumPy implementations used as same-run references by ``pbds bench perf``.

They are also independent checks of the engine (tests compare them to ``pbds.Policy``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["NumpyPlanarPBDS", "NumpyPlanarRMPflow", "NumpySphereAttractor"]


class NumpySphereAttractor:
    """Fig. 5a's policy on S^2 (attractor on sqrt(|x - g|^2 + eps^2) with Phi = y^2, round
    damping with gain k) in NumPy, computed in normal coordinates at x.

    In an orthonormal tangent frame E at x (exponential chart centred at x) the round metric is
    I and its Christoffel symbols vanish at the centre, so with the attractor's J = u^T E
    (u = (x - g)/s), Jdot qdot = d^2/dt^2 y(geodesic) = u.(-|v|^2 x) + (|v|^2 - (u.v)^2)/s:
    qdd = (J^T J + I)^-1 (J^T (-2 y - Jdot qdot) - k qdot), a = E qdd - |v|^2 x.
    """

    def __init__(self, goal: np.ndarray, gain: float = 4.0, eps: float = 1e-2) -> None:
        self.goal = np.asarray(goal, float)
        self.gain = float(gain)
        self.eps = float(eps)

    def acceleration(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        e1 = np.cross(x, [1.0, 0.0, 0.0] if abs(x[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        E = np.stack([e1, np.cross(x, e1)], axis=1)  # (3, 2)
        qd = E.T @ v
        d = x - self.goal
        s = np.sqrt(d @ d + self.eps**2)
        u = d / s
        J = u @ E  # (2,)
        vv = v @ v
        jdot = u @ (-vv * x) + (vv - (u @ v) ** 2) / s
        P = np.outer(J, J) + np.eye(2)
        r = J * (-2.0 * s - jdot) - self.gain * qd
        qdd = np.linalg.solve(P, r)
        return E @ qdd - vv * x


class NumpyPlanarPBDS:
    """The planar PBDS scene (goal distance attractor, damping, circle obstacles with the
    barrier metric of eq. 12 and the default weight of ``tasks.Obstacle``: eq. 13's toggle
    times min(1 + G/G_ref, 1e8), G = a / (2 x^(b+1)); ``stiffness=np.inf`` for eq. 13 alone)
    in NumPy, vectorised over circles."""

    def __init__(
        self,
        goal,
        centres,
        radii,
        gain=3.0,
        barrier=(20.0, 2.0),
        beta=5.0,
        eps=1e-2,
        stiffness=30.0,
    ):
        self.goal = np.asarray(goal, float)
        self.c = np.asarray(centres, float)
        self.r = np.asarray(radii, float)
        self.gain, self.beta, self.eps = float(gain), float(beta), float(eps)
        self.a, self.b = map(float, barrier)
        s = float(stiffness)
        self.g_ref = s if s == np.inf else max(s, self.b / (2.0 * self.a ** (1.0 / self.b)))

    def acceleration(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        P = np.eye(2)
        r = -self.gain * v
        d = x - self.goal
        s = np.sqrt(d @ d + self.eps**2)
        u = d / s
        ud = u @ v
        jdot = (v @ v - ud**2) / s
        P += np.outer(u, u)
        r += u * (-2.0 * s - jdot)
        dc = x - self.c  # (K, 2)
        n = np.sqrt(np.sum(dc**2, axis=1))
        uc = dc / n[:, None]
        dist = n - self.r
        xdot = uc @ v
        on = (xdot < 0) & (dist < self.beta)
        if np.any(on):
            ucn, nn, xd, dd = uc[on], n[on], xdot[on], dist[on]
            jd = (v @ v - xd**2) / nn
            G = 0.5 * self.a / dd ** (self.b + 1.0)
            w = np.minimum(1.0 + G / self.g_ref, 1e8)
            P += (ucn.T * w) @ ucn
            r += ucn.T @ (w * (G * xd**2 - jd))
        return np.linalg.solve(P, r)


class NumpyPlanarRMPflow:
    """A plain NumPy RMPflow for the planar scene (Cheng et al.'s RMPs: a goal attractor with
    a soft-normalised potential, one collision-avoidance RMP per circle with the barrier-type
    metric w(s) = s^-4 gated by the approach velocity, and a damper), pulled back and resolved
    with a pseudo-inverse. Used only as a speed reference, as RMPflow implementations are in
    NumPy (the design notes quote 177-208 us per call for this scene)."""

    def __init__(self, goal, centres, radii, gain=3.0, epsilon=0.2, alpha=1.0, eta=2.0):
        self.goal = np.asarray(goal, float)
        self.c = np.asarray(centres, float)
        self.r = np.asarray(radii, float)
        self.gain, self.epsilon, self.alpha, self.eta = gain, epsilon, alpha, eta

    def _collision(self, x, v, c, r):
        d = x - c
        n = np.linalg.norm(d)
        J = (d / n)[None, :]  # (1, 2)
        s = n - r
        sd = float((J @ v)[0])
        Jdot_v = (v @ v - sd**2) / n
        w = 1.0 / s**4
        u = 1e-2 + min(0.0, sd) * sd
        g = w * u
        grad_u = 2 * min(0.0, sd)
        Xi = 0.5 * sd * w * grad_u
        m = g + Xi
        grad_w = -4.0 / s**5
        xi = 0.5 * sd**2 * u * grad_w
        grad_phi = self.alpha * w * grad_w
        bx = self.eta * g * sd
        f = -grad_phi - xi - bx
        return J.T * m @ J, (J.T * (f - m * Jdot_v)).ravel()

    def acceleration(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        M = np.zeros((2, 2))
        f = np.zeros(2)
        d = x - self.goal
        n = np.linalg.norm(d)
        soft = d / (n + self.epsilon)
        M += np.eye(2)
        f += -2.0 * soft - self.gain * v
        for k in range(len(self.r)):
            Mk, fk = self._collision(x, v, self.c[k], self.r[k])
            M += Mk
            f += fk
        M += 0.1 * np.eye(2)  # damper
        f += -0.1 * self.gain * v
        return np.linalg.pinv(M) @ f
