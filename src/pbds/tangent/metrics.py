r"""Riemannian metrics on the embedding space R^{2d} of a task tangent bundle TN (Appx. D).

Index convention (used everywhere in ``pbds.tangent``)
-----------------------------------------------------
A point of TN, N embedded in R^d, is z = (x, xdot) in R^{2d} in *natural order*: z[:d] is
the embedded task position x, z[d:] its embedded velocity xdot. A metric is the (2d, 2d)
matrix G(x, xdot) in the basis (d/dx, d/dxdot); G[:d, :d] is the *position block*.

Appendix D works in the permuted coordinates (xdot, x) = sigma_TN(x, xdot); the block the
policy uses, "the lower-right quadrant" g^a of the permuted metric, is our G[:d, :d]. The
paper's (1-based, permuted) index s maps to our (0-based, natural) index s + d - 1 for
s <= d and s - d - 1 for s > d.

Christoffel symbols: ``Gamma[k, i, j]`` = Gamma^k_ij = 1/2 G^kh (d_i G_jh + d_j G_ih - d_h G_ij),
derivatives with respect to z (the convention of ``pbds.tasks.components``).

The policy needs only the position rows of the connection contracted with the vertical
(projected) vector V = (xdot, 0):

    L[k, i] = Gamma^k_ij V^j = Gamma[k, i, :d] @ xdot,   k < d,    L = [L_x | L_v]   (d, 2d)

``TangentMetric.connection`` returns (L_x, L_v); ``solve_force`` returns (G^-1)[:d, :d] F, the
position block of G^-1 applied to a force on the position block (Appx. D sets the velocity
components of the forces to zero).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds._pytree import pytree, static
from pbds.errors import DomainError, ShapeError
from pbds.tasks.components import BarrierMetric, Metric, power

__all__ = [
    "ConformalTangentMetric",
    "FunctionTangentMetric",
    "IdentityTangentMetric",
    "LiftedMetric",
    "PositionBarrierMetric",
    "TangentMetric",
    "VelocityBarrierMetric",
    "christoffel",
    "lift_metric",
]

Array = jax.Array


def christoffel(metric_fn: Callable[[Array], Array], z: Array) -> Array:
    """Gamma[k, i, j] = Gamma^k_ij of the Levi-Civita connection of ``metric_fn`` at z.

    ``metric_fn(z)`` is any smooth SPD-matrix-valued jax function of z (n,); the first
    derivatives come from one ``jax.jacfwd``.
    """
    G = metric_fn(z)
    n = G.shape[0]
    if G.shape != (n, n) or z.shape != (n,):
        raise ShapeError(f"metric of shape {G.shape} does not match a point of shape {z.shape}")
    dG = jax.jacfwd(metric_fn)(z)  # dG[a, b, c] = d_c G_ab
    # first kind: Gamma_{h i j} = 1/2 (d_i G_jh + d_j G_ih - d_h G_ij)
    first = 0.5 * (
        jnp.einsum("jhi->hij", dG) + jnp.einsum("ihj->hij", dG) - jnp.einsum("ijh->hij", dG)
    )
    return jnp.linalg.solve(G, first.reshape(n, n * n)).reshape(n, n, n)


class TangentMetric:
    """A metric G(x, xdot) on R^{2d} (natural order, see the module docstring).

    Subclasses define ``matrix``; ``connection``, ``solve_force`` and ``operative`` are derived
    generically by autodiff, and overridden in closed (log) form where G would overflow.
    """

    def matrix(self, x: Array, xdot: Array) -> Array:
        """G (2d, 2d) at (x, xdot)."""
        raise NotImplementedError

    @property
    def position_free(self) -> bool:
        """True when the base term L_x xdot is identically 0 (a conformal metric of the
        velocity alone, ``VelocityBarrierMetric``): the base form of a task without forces
        then has no force at all (``pbds.tangent.base_form``). The default False is safe."""
        return False

    def _checked(self, x: Array, xdot: Array) -> Array:
        G = self.matrix(x, xdot)
        d = x.shape[-1]
        if G.shape != (2 * d, 2 * d):
            raise ShapeError(
                f"{type(self).__name__} returned shape {G.shape}; a metric on TN in R^{2 * d} "
                f"must be ({2 * d}, {2 * d}) in the order (x, xdot)"
            )
        return G

    def christoffel(self, x: Array, xdot: Array) -> Array:
        """The full Gamma[k, i, j] (2d, 2d, 2d) at z = (x, xdot) (for tests and analysis)."""
        d = x.shape[-1]
        return christoffel(lambda z: self._checked(z[:d], z[d:]), jnp.concatenate([x, xdot]))

    def connection(self, x: Array, xdot: Array) -> tuple[Array, Array]:
        """(L_x, L_v), each (d, d): L[k, i] = Gamma^k_ij V^j for k < d, V = (xdot, 0).

        Without the full tensor: with K[h, i] = d_i (G V)_h and D = d_V G,
        Gamma_hij V^j = 1/2 (K[h, i] + D[i, h] - K[i, h]) (G symmetric), then L = G^-1 (.).
        """
        d = x.shape[-1]
        z = jnp.concatenate([x, xdot])
        V = jnp.concatenate([xdot, jnp.zeros_like(xdot)])

        def metric(z_):
            return self._checked(z_[:d], z_[d:])

        G, D = jax.jvp(metric, (z,), (V,))
        K = jax.jacfwd(lambda z_: metric(z_) @ V)(z)
        first = 0.5 * (K + D.T - K.T)
        L = jnp.linalg.solve(G, first)[:d]
        return L[:, :d], L[:, d:]

    # -- the base form's terms (``pbds.tangent.base_form``), S = I + L_v ------------------------
    def fibre_solve(self, x: Array, xdot: Array, rhs: Array) -> Array:
        """S^-1 rhs (d,)."""
        _, Lv = self.connection(x, xdot)
        return jnp.linalg.solve(jnp.eye(x.shape[-1]) + Lv, rhs)

    def fibre_weight(self, x: Array, xdot: Array, W: Array) -> Array:
        """S^T W S (d, d) for a weight W (d, d)."""
        _, Lv = self.connection(x, xdot)
        S = jnp.eye(x.shape[-1]) + Lv
        return S.T @ W @ S

    def base_term(self, x: Array, xdot: Array) -> Array:
        """L_x xdot (d,)."""
        Lx, _ = self.connection(x, xdot)
        return Lx @ xdot

    def solve_force(self, x: Array, xdot: Array, force: Array) -> Array:
        """(G^-1)[:d, :d] force (d,)."""
        d = x.shape[-1]
        G = self._checked(x, xdot)
        return jnp.linalg.solve(G, jnp.concatenate([force, jnp.zeros(d)]))[:d]

    def operative(self, x: Array, xdot: Array) -> Array:
        """The position block G[:d, :d] (the weight of a task whose weight is its metric)."""
        d = x.shape[-1]
        return self._checked(x, xdot)[:d, :d]

    @property
    def is_barrier(self) -> bool:
        """True for position-barrier metrics on distances (the rollout checks the start)."""
        return False

    @property
    def overflows(self) -> bool:
        """True when G itself may overflow float64 (it cannot then be its own weight)."""
        return False


@pytree
class IdentityTangentMetric(TangentMetric):
    """G = I_{2d}: flat, zero connection."""

    def matrix(self, x: Array, xdot: Array) -> Array:
        return jnp.eye(2 * x.shape[-1])

    def connection(self, x: Array, xdot: Array) -> tuple[Array, Array]:
        d = x.shape[-1]
        return jnp.zeros((d, d)), jnp.zeros((d, d))

    def solve_force(self, x: Array, xdot: Array, force: Array) -> Array:
        return force

    def operative(self, x: Array, xdot: Array) -> Array:
        return jnp.eye(x.shape[-1])


@pytree
class FunctionTangentMetric(TangentMetric):
    """G = fn(x, xdot), any smooth SPD (2d, 2d)-valued jax function (natural order).

    Velocity dependence and position/velocity coupling blocks are allowed; the Christoffel
    symbols come from ``christoffel`` by autodiff.
    """

    fn: Callable[[Array, Array], Array] = static()

    def matrix(self, x: Array, xdot: Array) -> Array:
        return self.fn(x, xdot)


@pytree
class LiftedMetric(TangentMetric):
    """The diagonal lift G(x, xdot) = blockdiag(g(x), g(x)) of a position-dependent metric.

    ``base`` is a ``pbds.tasks`` metric on N given in embedding coordinates (the behaviour
    metric of a base PBDS task). G does not depend on xdot and has no position/velocity
    coupling, so Gamma^x_{v x} = 0 (no "mass" term) and the position rows of the connection
    are the Levi-Civita connection of g: the tangent-bundle task then reproduces the base
    task (see ``pbds.tangent``). The velocity block never enters the policy of a block-diagonal
    metric; taking g there as well makes G a metric without choosing a scale.
    """

    base: Metric

    def matrix(self, x: Array, xdot: Array) -> Array:
        g = self.base.matrix(x)
        z = jnp.zeros_like(g)
        return jnp.block([[g, z], [z, g]])

    def connection(self, x: Array, xdot: Array) -> tuple[Array, Array]:
        d = x.shape[-1]
        if self.base.is_constant:
            return jnp.zeros((d, d)), jnp.zeros((d, d))
        return super().connection(x, xdot)

    def solve_force(self, x: Array, xdot: Array, force: Array) -> Array:
        if self.base.is_constant:
            return self.base.solve(x, force)
        return super().solve_force(x, xdot, force)


class _ConformalBase(TangentMetric):
    """G = e^lambda(x, xdot) blockdiag(G0, G0) with G0 constant, handled in log form.

    With l = lambda, the position rows of the connection are (V = (xdot, 0))

        L_x = 1/2 [xdot (d_x l)^T + (d_x l . xdot) I - G0^-1 d_x l (G0 xdot)^T],
        L_v = 1/2 xdot (d_xdot l)^T,

    and (G^-1)[:d, :d] F = e^-l G0^-1 F: e^l cancels, so nothing overflows however large the
    barrier gets. ``matrix`` (e^l, for tests) is the only place e^l is formed.
    """

    G0: Array | None

    def log_factor(self, x: Array, xdot: Array) -> Array:
        raise NotImplementedError

    def _G0(self, d: int) -> Array:
        return jnp.eye(d) if self.G0 is None else self.G0

    def log_factor_grads(self, x: Array, xdot: Array) -> tuple[Array, Array]:
        """(d_x l, d_xdot l) (d,) each; autodiff by default, closed forms where overridden."""
        return jax.grad(self.log_factor, argnums=(0, 1))(x, xdot)

    def matrix(self, x: Array, xdot: Array) -> Array:
        d = x.shape[-1]
        g = jnp.exp(self.log_factor(x, xdot)) * self._G0(d)
        z = jnp.zeros_like(g)
        return jnp.block([[g, z], [z, g]])

    def connection(self, x: Array, xdot: Array) -> tuple[Array, Array]:
        d = x.shape[-1]
        gx, gv = self.log_factor_grads(x, xdot)
        eye = jnp.eye(d)
        if self.G0 is None:
            back = jnp.outer(gx, xdot)
        else:
            back = jnp.outer(jnp.linalg.solve(self.G0, gx), self.G0 @ xdot)
        Lx = 0.5 * (jnp.outer(xdot, gx) + (gx @ xdot) * eye - back)
        Lv = 0.5 * jnp.outer(xdot, gv)
        return Lx, Lv

    # closed forms without matrix products (elementwise, fused by XLA): L_v = u gv^T with
    # u = xdot / 2 and gv = d_xdot l, so S^-1 = I - u gv^T / (1 + gv . u) (Sherman-Morrison)
    # and S^T W S = W + gv (W^T u)^T + (W u) gv^T + (u . W u) gv gv^T.
    def fibre_solve(self, x: Array, xdot: Array, rhs: Array) -> Array:
        gv = self.log_factor_grads(x, xdot)[1]
        u = 0.5 * xdot
        return rhs - u * (jnp.sum(gv * rhs) / (1.0 + jnp.sum(gv * u)))

    def fibre_weight(self, x: Array, xdot: Array, W: Array) -> Array:
        gv = self.log_factor_grads(x, xdot)[1]
        u = 0.5 * xdot
        Wu = jnp.sum(W * u[None, :], axis=1)
        uW = jnp.sum(W * u[:, None], axis=0)
        return (
            W
            + gv[:, None] * uW[None, :]
            + Wu[:, None] * gv[None, :]
            + jnp.sum(u * Wu) * gv[:, None] * gv[None, :]
        )

    def base_term(self, x: Array, xdot: Array) -> Array:
        if self.position_free:
            return jnp.zeros_like(x)
        gx = self.log_factor_grads(x, xdot)[0]
        if self.G0 is None:
            return jnp.sum(gx * xdot) * xdot - 0.5 * jnp.sum(xdot * xdot) * gx
        return jnp.sum(gx * xdot) * xdot - 0.5 * (xdot @ self.G0 @ xdot) * jnp.linalg.solve(
            self.G0, gx
        )

    def solve_force(self, x: Array, xdot: Array, force: Array) -> Array:
        f = force if self.G0 is None else jnp.linalg.solve(self.G0, force)
        return jnp.exp(-self.log_factor(x, xdot)) * f

    def operative(self, x: Array, xdot: Array) -> Array:
        d = x.shape[-1]
        return jnp.exp(self.log_factor(x, xdot)) * self._G0(d)


def _as_G0(G0: Any) -> Array | None:
    if G0 is None:
        return None
    G = np.atleast_2d(np.asarray(G0, dtype=np.float64))
    if G.shape[0] != G.shape[1] or not np.allclose(G, G.T) or np.linalg.eigvalsh(G).min() <= 0:
        raise DomainError("G0 must be a symmetric positive-definite matrix")
    return jnp.asarray(G)


@pytree
class ConformalTangentMetric(_ConformalBase):
    """G = exp(log_factor(x, xdot)) blockdiag(G0, G0), G0 constant SPD (identity if None).

    For metrics that are a scalar times a constant matrix and may overflow (barriers):
    everything is computed from ``log_factor``, see ``_ConformalBase``.
    """

    fn: Callable[[Array, Array], Array] = static()
    G0: Array | None = None
    overflows_: bool = static(default=True)

    def __init__(self, fn: Callable, G0: Any = None, overflows: bool = True) -> None:
        object.__setattr__(self, "fn", fn)
        object.__setattr__(self, "G0", _as_G0(G0))
        object.__setattr__(self, "overflows_", bool(overflows))

    def log_factor(self, x: Array, xdot: Array) -> Array:
        return jnp.asarray(self.fn(x, xdot)).reshape(())

    @property
    def overflows(self) -> bool:
        return self.overflows_


@pytree
class VelocityBarrierMetric(_ConformalBase):
    """A velocity-barrier metric enforcing the speed limit |xdot| < vmax (Sec. IV-B).

    G = e^l(|xdot|) blockdiag(G0, G0) with, for s = 1 - |xdot|^2 / vmax^2,

        l = a / (b s^b) - a / b          (g = 1 at rest, l -> infinity at the limit),

    the velocity analogue of eq. 12 (``barrier=(a, b)``). The speed is the Euclidean norm of
    the embedded velocity (for SO(3) in R^9, |Rdot|_F = sqrt(2) |omega|). s is clamped at
    ``s_min``, so beyond the limit the barrier is flat: it keeps a limit, it does not restore one.

    On f = Id_R its "mass" term is Xi^v = 1/2 (d_v l) xdot = a xdot^2 / (vmax^2 s^(b+1)); the
    policy's denominator grows like s^(-2b-2) near the limit (see ``pbds.tangent``).
    """

    vmax: Array
    a: Array
    b: Array
    G0: Array | None = None
    s_min: float = static(default=1e-12)

    def __init__(
        self,
        vmax: float,
        barrier: tuple[float, float] = (1.0, 1.0),
        G0: Any = None,
        s_min: float = 1e-12,
    ) -> None:
        a, b = barrier
        if not (np.isfinite(vmax) and vmax > 0):
            raise DomainError(f"vmax must be positive and finite, got {vmax}")
        if not (np.isfinite(a) and np.isfinite(b)) or a <= 0 or b <= 0:
            raise DomainError(f"barrier needs a > 0 and b > 0, got (a, b) = ({a}, {b})")
        object.__setattr__(self, "vmax", jnp.asarray(float(vmax)))
        object.__setattr__(self, "a", jnp.asarray(float(a)))
        object.__setattr__(self, "b", jnp.asarray(float(b)))
        object.__setattr__(self, "G0", _as_G0(G0))
        object.__setattr__(self, "s_min", float(s_min))

    def slack(self, xdot: Array) -> Array:
        """s = 1 - |xdot|^2 / vmax^2, clamped at ``s_min``."""
        return jnp.maximum(1.0 - (xdot @ xdot) / self.vmax**2, self.s_min)

    def log_factor(self, x: Array, xdot: Array) -> Array:
        s = self.slack(xdot)
        return self.a / (self.b * power(s, self.b)) - self.a / self.b

    def log_factor_grads(self, x: Array, xdot: Array) -> tuple[Array, Array]:
        """d_x l = 0, d_xdot l = (dl/ds) (ds/dxdot) = 2 a xdot / (vmax^2 s^(b+1)) (0 where s
        is clamped)."""
        raw = 1.0 - (xdot @ xdot) / self.vmax**2
        s = jnp.maximum(raw, self.s_min)
        dl_ds = -self.a / power(s, self.b + 1.0)
        gv = jnp.where(raw > self.s_min, dl_ds * (-2.0 / self.vmax**2), 0.0) * xdot
        return jnp.zeros_like(x), gv

    @property
    def position_free(self) -> bool:
        return True

    @property
    def overflows(self) -> bool:
        return True


@pytree
class PositionBarrierMetric(_ConformalBase):
    """The diagonal lift of the obstacle metric of eq. 12, g = exp(a / (b x^b)), in log form."""

    base: BarrierMetric
    G0: Array | None = None

    def log_factor(self, x: Array, xdot: Array) -> Array:
        return self.base.log_metric(x)

    @property
    def is_barrier(self) -> bool:
        return True

    @property
    def overflows(self) -> bool:
        return True


def lift_metric(metric: Metric) -> TangentMetric:
    """The velocity-independent block-diagonal lift of a ``pbds.tasks`` metric (LiftedMetric)."""
    if isinstance(metric, TangentMetric):
        return metric
    if isinstance(metric, BarrierMetric):
        return PositionBarrierMetric(metric, None)
    if isinstance(metric, Metric):
        return LiftedMetric(metric)
    raise DomainError(f"cannot lift {type(metric).__name__} to a tangent-bundle metric")
