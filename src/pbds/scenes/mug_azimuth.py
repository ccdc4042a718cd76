"""Choice of the grasp point around the rim (the grasp azimuth), a function of the mug position."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["GraspSelector", "grasp_azimuth"]

Array = jax.Array


def grasp_azimuth(mug_base: Array, robot_base: Any = (0.0, 0.0)) -> Array:
    """Unit (2,) horizontal direction from the robot base to the mug: the grasp point is the
    rim point on the far side of the mug (a top grasp reached over the mug, the widest reach;
    the rim point nearest the base needs the elbow folded to its limit for mugs close to the
    base)."""
    d = mug_base[:2] - jnp.asarray(robot_base)[:2]
    n = jnp.sqrt(d @ d)
    return jnp.where(n > 1e-9, d / jnp.where(n > 1e-9, n, 1.0), jnp.array([1.0, 0.0]))


class GraspSelector:
    """Chooses the grasp azimuth phi around the rim (the rim point where the hand closes).

    Candidates: ``n`` azimuths evenly spaced around the rim.
    For each, the hand (its own spheres, both fingers' and link 7's) is placed at the grasp
    pose (hand centre on the rim, approach axis down, closing direction radial) and its
    clearance to every box is computed. Candidates clearing by at least ``clearance_ok`` are
    feasible; among them the one whose grasp point lies nearest ``preferred_reach`` from the
    robot base (horizontally) wins (the Panda's most comfortable top grasps: near mugs are
    grasped on their far side, far mugs on their near side), else the one with the most
    clearance. A pure function of the mug position (evaluated at every call in mode 0,
    frozen in mode 1).
    """

    def __init__(
        self,
        robot: Any,
        boxes: list,
        mug_radius: float,
        mug_height: float,
        n: int = 24,
        clearance_ok: float = 0.03,
        preferred_reach: float = 0.45,
    ) -> None:
        k_hc = robot.frame_names.index("hand_centre")
        T_inv = np.linalg.inv(np.asarray(robot.T_link_frame)[k_hc])  # link -> hand centre
        c = np.asarray(robot.sphere_centres_link)
        sel = np.flatnonzero(robot.sphere_link == robot.frame_links[k_hc])
        self.local = (T_inv[:3, :3] @ c[sel].T).T + T_inv[:3, 3]  # in the hand-centre frame
        self.radii = np.asarray(robot.sphere_radii)[sel]
        self.box_c = np.stack([b[1] for b in boxes])
        self.box_R = np.stack([b[2] for b in boxes])
        self.box_h = np.stack([b[3] for b in boxes])
        self.n = int(n)
        self.clearance_ok = float(clearance_ok)
        self.preferred_reach = float(preferred_reach)
        self.hysteresis = 0.1
        self.mug_radius = float(mug_radius)
        self.mug_height = float(mug_height)

    def clearances(self, mug_base: Array, azimuths: Array, xp: Any = jnp) -> Array:
        """(n,) hand-box clearance at the grasp pose for unit azimuths (n, 2) (the hand is
        symmetric about its closing axis to within a few mm, so one closing sign is checked).
        ``xp`` is ``jax.numpy`` (inside compiled code) or ``numpy`` (on the host)."""
        u = azimuths
        n = u.shape[0]
        zero = xp.zeros((n, 1))
        y = xp.concatenate([u, zero], axis=1)  # closing direction, radial
        x = xp.concatenate([-u[:, 1:2], u[:, 0:1], zero], axis=1)  # y x z with z = -e3
        z = xp.broadcast_to(xp.asarray([0.0, 0.0, -1.0]), (n, 3))
        R = xp.stack([x, y, z], axis=2)  # (n, 3, 3) hand-centre frame -> world
        g = mug_base + xp.concatenate([self.mug_radius * u, xp.full((n, 1), self.mug_height)], 1)
        pts = g[:, None, :] + xp.einsum("nij,mj->nmi", R, self.local)  # (n, M, 3)
        rel = pts[:, None] - self.box_c[None, :, None]  # (n, B, M, 3)
        p = xp.einsum("bji,nbmj->nbmi", self.box_R, rel)
        q = xp.abs(p) - self.box_h[None, :, None]
        qmax = xp.max(q, axis=-1)
        outside = xp.sqrt(xp.sum(xp.maximum(q, 0.0) ** 2, axis=-1))
        d = xp.where(qmax > 0.0, outside, qmax) - self.radii[None, None]
        return xp.min(d.reshape(n, -1), axis=1)

    def choose(
        self,
        mug_base: Array,
        robot_base: Any = (0.0, 0.0),
        previous: Array | None = None,
        moving: Any = False,
        xp: Any = jnp,
    ) -> Array:
        """The chosen unit azimuth (2,); ``previous`` (if given) is kept unless another
        candidate scores ``hysteresis`` higher while the mug moves (no flicker between
        near-equal choices), 1/20 of that at rest. ``xp``: ``jax.numpy`` or ``numpy``."""
        mug_base = xp.asarray(mug_base, dtype=xp.float64)
        d = mug_base[:2] - xp.asarray(robot_base, dtype=xp.float64)[:2]
        nd = xp.sqrt(d @ d)
        far = xp.where(nd > 1e-9, d / xp.where(nd > 1e-9, nd, 1.0), xp.asarray([1.0, 0.0]))
        ang = np.arange(self.n) * (2 * np.pi / self.n)
        c, s_ = np.cos(ang), np.sin(ang)
        cand = xp.stack([c * far[0] - s_ * far[1], s_ * far[0] + c * far[1]], axis=1)
        bonus = xp.zeros(self.n)
        if previous is not None:
            cand = xp.concatenate([xp.asarray(previous)[None], cand])
            h = xp.where(moving, self.hysteresis, 0.05 * self.hysteresis)
            bonus = xp.concatenate([xp.full(1, h), bonus])
        clear = self.clearances(mug_base, cand, xp)
        feasible = clear >= self.clearance_ok
        g = mug_base[:2] - xp.asarray(robot_base, dtype=xp.float64)[:2] + self.mug_radius * cand
        reach = xp.sqrt(xp.sum(g * g, axis=1))
        pref = 1.0 / (1.0 + xp.abs(reach - self.preferred_reach) / 0.05)
        score = xp.where(feasible, 1.0 + pref + bonus, clear / self.clearance_ok)
        return cand[xp.argmax(score)]
