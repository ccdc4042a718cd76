r"""RMPflow: the GDS/RMP combination of Cheng et al., as the PBDS paper describes it (Sec. IV-A).

Each task is a *geometric dynamical system* (GDS) on its task space with a metric G(y, ydot)
that may depend on the velocity. In task coordinates y (a chart of the task manifold N)

    (G + Xi_G) yddot = -grad Phi + F_D - xi_G,
    (Xi_G)_jk = 1/2 sum_i ydot_i dG_ji / dydot_k            (Xi_G = 1/2 sum_i ydot_i d_ydot g_i)
    xi_G      = (d_y G [ydot]) ydot - 1/2 grad_y (ydot^T G ydot)

(Xi_G as Cheng et al. define it; PBDS.jl uses its transpose, the same matrix for the
tangent-bundle metrics of Fig. 5). This is the natural-form RMP (f, M) with
f = -grad Phi + F_D - xi_G and M = G + Xi_G. RMPs are pulled back through the task Jacobian,
f <- J^T (f - M Jdot qd), M <- J^T M J, summed over tasks and resolved with a pseudo-inverse,
qdd = (sum M)^+ (sum f).

Everything here is exact for velocity-dependent metrics, but a ``pbds.tasks.Task`` metric is
position-dependent: velocity dependence enters through the tangent-bundle pullback below, a
velocity-dependent weight folded into the metric, or an explicit ``GDSMetric``.

Chart dependence (the point of the comparison, Sec. IV-A, eq. 10-11). A metric given in the
embedding coordinates of a non-Euclidean task manifold (the identity of R^3 for the damping
task on S^2) lives on the tangent bundle; GDS keeps the horizontal (velocity) block of its
pullback to a chart of TN, with the acceleration block the identity:

    G(y, ydot) = Jpsi^T Gbar Jpsi + Jpsi_av^T Jpsi_av,     Jpsi_av = d(Jpsi(y) ydot) / dy,

with psi the chart's parametrisation. The second term depends on the chart and on the velocity,
so the policy changes with the choice of charts. Task charts follow the robot's scheme by
default (``task_charts="follow"``): a task whose manifold is the robot's own uses the robot's
current chart, other non-Euclidean task manifolds choose their chart automatically.

Mapping of ``pbds.tasks.Task`` fields onto a GDS (our choice, stated):

- behaviour metric g -> GDS metric G (position-dependent unless a ``GDSMetric`` is given);
- potential Phi -> potential force -grad Phi; dissipation F_D -> damping force (F_D = -B ydot);
- weight: RMPflow has no separate weight, its metric is also its priority. ``MetricWeight``
  (weight = metric, the default of attractors and damping) leaves G = g. A scalar weight w on a
  one-dimensional task (the toggle of eq. 13 on an obstacle distance) or a scalar
  ``ConstantWeight`` multiplies the metric, G(y, ydot) = w(y, ydot) g(y), as RMPflow's own
  collision RMPs scale their metric by a velocity-dependent factor. Other weights are refused.

Barrier metrics g = exp(a / (b x^b)) overflow; for those tasks G, Xi_G and xi_G all carry the
factor e^l (l = log g) and the RMP is kept as (e^l m~, e^l u h) with finite m~, h. The resolve
then solves the equivalent augmented system

    [ B       U       ] [qdd]   [ r_B ]          lambda_k = e^l_k (m~_k u_k^T qdd - h_k)
    [ m~ U^T  -e^-l   ] [lam] = [ h   ]

(B, r_B the sum of all other RMPs), which is exact for every l and stays finite when e^l does
not exist in float64; the heavy tasks then act as the constraints they tend to.

Scaling: with K barrier rows the augmented system is (m + K) x (m + K) (K = 1,334 for a Panda
among 24 boxes: a dense SVD of 1,341 x 1,341 per call). Eliminating lambda_k of a row is exact:
it adds e^l_k m~_k u_k u_k^T to B and e^l_k h_k u_k to r_B (the row's RMP pulled back). So when
K exceeds ``heavy_rows`` (default 32), only the ``heavy_rows`` active rows of largest l stay in
the augmented system (m + heavy_rows) and every other active row is folded into (B, r_B); the
result is the same system, solved with the same pseudo-inverse, as long as no folded row has
l > ``FOLD_LOG_CAP`` (25, e^l = 7e10: more than ``heavy_rows`` rows that close to contact at
once), beyond which a folded row's weight is capped at e^25.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds._pytree import pytree, static
from pbds._validate import rcond_value
from pbds.errors import DomainError
from pbds.fold import Node, check_children, leaves
from pbds.manifolds import Manifold
from pbds.manifolds.base import check_manifold
from pbds.policy import PolicyBase, push_jet
from pbds.tasks.components import ConstantWeight, Metric, MetricWeight
from pbds.tasks.task import Task

__all__ = ["FOLD_LOG_CAP", "GDSMetric", "RMPflow", "fold_light_rows", "gds_rmp", "svd_solve"]

Array = jax.Array


@pytree
class GDSMetric(Metric):
    """A velocity-dependent GDS metric G(y, ydot) for RMPflow tasks (``fn(y, ydot) -> (n, n)``).

    ``coords="chart"`` (default): ``fn`` takes chart coordinates of the task manifold.
    ``coords="embedding"``: ``fn`` takes embedding coordinates and is pulled back through the
    tangent bundle of the chart (module docstring). PBDS behaviour metrics are position-only, so
    a ``Policy`` refuses this metric.
    """

    fn: Callable[[Array, Array], Array] = static()
    coords: str = static(default="chart")

    def gds_matrix(self, y: Array, ydot: Array) -> Array:
        return self.fn(y, ydot)

    def matrix(self, y: Array) -> Array:
        raise DomainError("GDSMetric is velocity-dependent; only pbds.baselines.RMPflow uses it")


def svd_solve(A: Array, b: Array, rcond: float = 1e-13) -> Array:
    """A^+ b via the SVD (A square, not necessarily symmetric), dropping sigma < rcond sigma_max."""
    U, s, Vt = jnp.linalg.svd(A)
    keep = s > rcond * s[0]
    inv = jnp.where(keep, 1.0 / jnp.where(keep, s, 1.0), 0.0)
    return Vt.T @ (inv * (U.T @ b))


FOLD_LOG_CAP = 25.0
"""Largest log barrier metric l of a row folded into (B, r_B) (module docstring)."""


def fold_light_rows(B: Array, rB: Array, heavy: tuple[Array, ...], keep: int) -> tuple:
    """(B', r_B', the ``keep`` kept rows (u, m~, l, h)): the active barrier rows (m~ > 0) of
    largest l are kept for the augmented system, every other active row k is folded in as
    B += e^l m~ u u^T, r_B += e^l h u (l capped at ``FOLD_LOG_CAP``; module docstring).
    ``heavy`` = (U (K, m), m~ (K,), l (K,), h (K,), ...) with K > keep."""
    U, mt, l, h = heavy[:4]
    active = mt > 0
    _, idx = jax.lax.top_k(jnp.where(active, l, -jnp.inf), keep)
    fold = active & ~jnp.zeros(mt.shape, bool).at[idx].set(True)
    e = jnp.where(fold, jnp.exp(jnp.minimum(jnp.where(fold, l, 0.0), FOLD_LOG_CAP)), 0.0)
    B = B + jnp.einsum("k,ki,kj->ij", jnp.where(fold, e * mt, 0.0), U, U)
    rB = rB + U.T @ jnp.where(fold, e * h, 0.0)
    return B, rB, (U[idx], mt[idx], l[idx], h[idx])


def _cond(A: Array) -> Array:
    s = jnp.linalg.svd(A, compute_uv=False)
    return jnp.where(s[0] > 0, s[-1] / jnp.where(s[0] > 0, s[0], 1.0), 0.0)


# -- how a Task becomes a GDS ----------------------------------------------------------------
def _weight_factor(task: Task) -> Callable[[Array, Array], Array] | None:
    """The scalar that multiplies the metric (None: weight = metric). Raises DomainError."""
    w = task.weight
    if isinstance(w, MetricWeight):
        return None
    if isinstance(w, ConstantWeight) and np.ndim(w.W) == 0:
        return lambda y, yd: w.W
    N = task.manifold
    if N.is_euclidean and N.dim == 1:
        return lambda y, yd: w(y, yd)[0, 0]
    raise DomainError(
        f"task {task.name!r}: RMPflow folds a task's weight into its metric and can only do so "
        "for weight=metric, scalar constant weights or one-dimensional tasks"
    )


def _check_task(task: Task) -> None:
    _weight_factor(task)
    if task.metric.is_barrier and not task.manifold.is_euclidean:
        raise DomainError(f"task {task.name!r}: barrier metrics need a Euclidean (distance) task")


def _pulled(task: Task, coords: str) -> bool:
    return coords == "embedding" and not task.manifold.is_euclidean


def _task_force(task: Task, chart: Any, y: Array, yd: Array) -> Array:
    """-grad Phi + F_D in chart coordinates of N (embedding components pulled back, eq. 15)."""
    N = task.manifold
    force = jnp.zeros(y.shape[-1])

    def psi(z):
        return N.chart_to_embedding(chart, z)

    if task.dissipation is not None:
        if _pulled(task, task.dissipation.coords):
            x, xd = jax.jvp(psi, (y,), (yd,))
            force = force + jax.jacfwd(psi)(y).T @ task.dissipation(x, xd)
        else:
            force = force + task.dissipation(y, yd)
    if task.potential is not None:
        if _pulled(task, task.potential.coords):
            force = force - jax.grad(lambda z: task.potential(psi(z)))(y)
        else:
            force = force - jax.grad(task.potential)(y)
    return force


def _gds_metric_fn(task: Task, chart: Any) -> Callable[[Array, Array], Array]:
    """G(y, ydot) in chart ``chart`` of N, weight factor included (module docstring)."""
    m = task.metric
    N = task.manifold
    velocity = isinstance(m, GDSMetric)

    def raw(z, zd):
        return m.gds_matrix(z, zd) if velocity else m.matrix(z)

    if _pulled(task, m.coords):

        def psi(z):
            return N.chart_to_embedding(chart, z)

        def base(y, yd):
            Jpsi = jax.jacfwd(psi)(y)
            # Jpsi_av = d(Jpsi(y) ydot)/dy: the velocity-position block of T(psi) (eq. 10).
            Jav = jax.jacfwd(lambda z: jax.jvp(psi, (z,), (yd,))[1])(y)
            Gbar = raw(psi(y), Jpsi @ yd)
            return Jpsi.T @ Gbar @ Jpsi + Jav.T @ Jav

    else:
        base = raw
    fac = _weight_factor(task)
    if fac is None:
        return base
    return lambda y, yd: fac(y, yd) * base(y, yd)


def gds_rmp(G: Callable[[Array, Array], Array], y: Array, yd: Array, force: Array):
    """Natural-form RMP (f, M) of the GDS with metric G at (y, ydot) and force -grad Phi + F_D.

    M = G + Xi_G and f = force - xi_G with Xi_G, xi_G of Cheng et al. (module docstring).
    """
    Gv = G(y, yd)
    # [j, i, k] = dG_ji / dy_k and dG_ji / dydot_k, by forward mode in one pass.
    dGdy, dGdv = jax.jacfwd(G, argnums=(0, 1))(y, yd)
    Xi = 0.5 * jnp.einsum("jik,i->jk", dGdv, yd)
    Gdot = jnp.einsum("jik,k->ji", dGdy, yd)  # sum_k dG/dy_k ydot_k
    xi = Gdot @ yd - 0.5 * jnp.einsum("j,jik,i->k", yd, dGdy, yd)
    return force - xi, Gv + Xi


def _chart_of(task: Task, robot: Manifold, robot_chart: Any, scheme: Any, y_embed: Array):
    N = task.manifold
    if scheme is not None and scheme != "follow":
        return N.chart_index(scheme) if isinstance(scheme, str) else scheme
    if N == robot:
        return robot_chart
    return N.choose_chart(y_embed)


def _regular_contribution(task, jet, robot, robot_chart, scheme):
    """(J^T M J, J^T (f - M Jdot qd), energy) of one non-barrier task (not a family)."""
    N = task.manifold
    if N.is_euclidean:
        c = 0
        y, u, k, J = jet
    else:
        c = _chart_of(task, robot, robot_chart, scheme, jet[0])
        y, u, k, J = push_jet(lambda z: N.embedding_to_chart(c, z), jet)
    G = _gds_metric_fn(task, c)
    f, M = gds_rmp(G, y, u, _task_force(task, c, y, u))
    energy = 0.5 * u @ G(y, u) @ u
    if task.potential is not None:
        if _pulled(task, task.potential.coords):
            energy = energy + task.potential(N.chart_to_embedding(c, y))
        else:
            energy = energy + task.potential(y)
    return J.T @ M @ J, J.T @ (f - M @ k), energy


def _barrier_item(task, jet):
    """RMP of one barrier task in log form: (u = J^T, m~, l, h, log kinetic energy).

    G = s(y, ydot) e^l(y): M = e^l m~ with m~ = s + 1/2 ydot ds/dydot; f = e^l f~ with
    f~ = e^-l (F_D - grad Phi) - 1/2 (s l' + ds/dy) ydot^2; h = f~ - m~ Jdot qd.
    """
    y, u, k, J = jet
    metric = task.metric
    fac = _weight_factor(task)
    s_fn = (lambda y_, u_: jnp.ones(())) if fac is None else fac
    l = metric.log_metric(y)
    dl = jax.grad(metric.log_metric)(y)[0]
    s = s_fn(y, u)
    s_y = jax.grad(s_fn, argnums=0)(y, u)[0]
    s_v = jax.grad(s_fn, argnums=1)(y, u)[0]
    mt = s + 0.5 * u[0] * s_v
    ft = -0.5 * (s * dl + s_y) * u[0] ** 2
    if task.dissipation is not None or task.potential is not None:
        ft = ft + jnp.exp(-l) * _task_force(task, 0, y, u)[0]
    h = ft - mt * k[0]
    v2 = u[0] ** 2
    ok = (s > 0) & (v2 > 0)
    logk = jnp.where(ok, l + jnp.log(0.5 * jnp.where(ok, s * v2, 1.0)), -jnp.inf)
    return J[0], mt, l, h, logk


@pytree
class RMPflow(PolicyBase):
    """The GDS/RMP policy (RMPflow, Cheng et al.) built from ``pbds.tasks.Task`` objects.

    Same interface as ``pbds.Policy``: ``chart_acceleration`` (pure, jit-able, used by
    ``pbds.rollout``), ``embedding_acceleration`` and the validated ``acceleration(x, v)``.
    ``task_charts``: ``"follow"`` (default; see module docstring), a chart name or index used
    for every non-Euclidean task manifold, or per call through ``chart_acceleration``.
    ``resolve_rcond``: relative singular-value cut-off of the pseudo-inverse.
    ``heavy_rows``: barrier rows kept in the augmented resolve when there are more (the
    others are folded into the joint-space sum; module docstring).
    """

    manifold: Manifold = static()
    children: tuple[Any, ...]
    task_charts: Any = static(default="follow")
    rcond: float = static(default=1e-10)
    resolve_rcond: float = static(default=1e-13)
    heavy_rows: int = static(default=32)

    def __init__(
        self,
        manifold: Manifold,
        tasks: Sequence[Any],
        task_charts: Any = "follow",
        rcond: float = 1e-10,
        resolve_rcond: float = 1e-13,
        heavy_rows: int = 32,
    ) -> None:
        check_manifold(manifold, "RMPflow")
        if isinstance(tasks, (Task, Node)):
            tasks = [tasks]
        children = tuple(tasks)
        check_children(children, manifold.embed_dim, f"RMPflow on {manifold!r}")
        object.__setattr__(self, "manifold", manifold)
        object.__setattr__(self, "children", children)
        object.__setattr__(self, "task_charts", task_charts)
        object.__setattr__(self, "rcond", rcond_value(rcond))
        object.__setattr__(self, "resolve_rcond", rcond_value(resolve_rcond, "resolve_rcond"))
        if not (isinstance(heavy_rows, (int, np.integer)) and heavy_rows >= 1):
            raise DomainError(f"RMPflow: heavy_rows must be an integer >= 1, got {heavy_rows!r}")
        object.__setattr__(self, "heavy_rows", int(heavy_rows))
        for t in self.tasks:
            _check_task(t)

    @property
    def tasks(self) -> list[Task]:
        """The leaf tasks, depth first."""
        return leaves(self.children)

    # -- pure core -------------------------------------------------------------------------
    def _accumulate(self, chart, q, qd, task_charts=None):
        """Regular RMP sums (B, r_B), stacked barrier RMPs, and the GDS energy."""
        M = self.manifold
        m = M.dim
        B = jnp.zeros((m, m))
        rB = jnp.zeros(m)
        energy = jnp.zeros(())
        heavy: list[tuple[Array, ...]] = []
        leaves = self.tasks
        if task_charts is None:
            task_charts = (self.task_charts,) * len(leaves)
        elif isinstance(task_charts, (str, int)):
            task_charts = (task_charts,) * len(leaves)
        elif len(task_charts) != len(leaves):
            raise DomainError(f"task_charts needs {len(leaves)} entries")
        schemes = iter(task_charts)

        def visit(children, jet):
            nonlocal B, rB, energy
            for child in children:
                if isinstance(child, Node):
                    visit(child.children, child.map.jet(jet))
                    continue
                scheme = next(schemes)
                y, u, k, J = child.map.jet(jet)  # closed forms where the map has them
                tjet = (y, u, k, J.dense())
                if child.metric.is_barrier:
                    if child.batch is None:
                        heavy.append(tuple(a[None] for a in _barrier_item(child, tjet)))
                    else:
                        heavy.append(jax.vmap(lambda j, t=child: _barrier_item(t, j))(tjet))
                    continue

                def one(j, t=child, s=scheme):
                    return _regular_contribution(t, j, M, chart, s)

                if child.batch is None:
                    dP, dr, e = one(tjet)
                else:
                    dP, dr, e = jax.vmap(one)(tjet)
                    dP, dr, e = dP.sum(0), dr.sum(0), e.sum()
                B, rB, energy = B + dP, rB + dr, energy + e

        visit(self.children, self.root_jet(chart, q, qd))
        if heavy:
            stacked = tuple(jnp.concatenate(parts) for parts in zip(*heavy, strict=True))
        else:
            stacked = None
        return B, rB, stacked, energy

    def _resolve(self, B, rB, heavy):
        if heavy is None:
            return svd_solve(B, rB, self.resolve_rcond), _cond(B)
        # Rank diagnostic: the same sum with every barrier mass capped at 1 (for PSD terms the
        # null space of a sum does not depend on the positive coefficients).
        U, mt, l = heavy[:3]
        on = mt > 0
        scale = jnp.where(on, jnp.minimum(mt * jnp.exp(jnp.minimum(l, 700.0)), 1.0), 0.0)
        Bhat = B + jnp.einsum("k,ki,kj->ij", scale, U, U)
        if U.shape[0] > self.heavy_rows:
            B, rB, heavy = fold_light_rows(B, rB, heavy, self.heavy_rows)
        U, mt, l, h = heavy[:4]
        K, m = U.shape
        active = mt > 0
        c2 = jnp.exp(-l)
        top = jnp.concatenate([B, U.T], axis=1)
        on_rows = jnp.concatenate([mt[:, None] * U, -jnp.diag(c2)], axis=1)
        off_rows = jnp.concatenate([jnp.zeros((K, m)), -jnp.eye(K)], axis=1)
        bottom = jnp.where(active[:, None], on_rows, off_rows)
        A = jnp.concatenate([top, bottom], axis=0)
        rhs = jnp.concatenate([rB, jnp.where(active, h, 0.0)])
        qdd = svd_solve(A, rhs, self.resolve_rcond)[:m]
        return qdd, _cond(Bhat)

    def chart_terms(self, chart: Any, q: Array, qd: Array, task_charts: Any = None):
        """(sum J^T M J, sum J^T (f - M Jdot qd)) over the non-barrier tasks, and the stacked
        barrier RMPs (u, m~, l, h, log energy) or None."""
        B, rB, heavy, _ = self._accumulate(chart, q, qd, task_charts)
        return B, rB, heavy

    def chart_acceleration(
        self, chart: Any, q: Array, qd: Array, task_charts: Any = None
    ) -> tuple[Array, Array]:
        """(qdd, rcond) in chart coordinates of M (rcond: sigma_min / sigma_max of sum M)."""
        B, rB, heavy, _ = self._accumulate(chart, q, qd, task_charts)
        return self._resolve(B, rB, heavy)

    def chart_lyapunov(self, chart: Any, q: Array, qd: Array) -> tuple[Array, Array]:
        """GDS energy sum 1/2 ydot^T G ydot + Phi split as (non-barrier, log barrier kinetic)."""
        _, _, heavy, energy = self._accumulate(chart, q, qd)
        lb = -jnp.inf if heavy is None else jax.scipy.special.logsumexp(heavy[4])
        return energy, jnp.asarray(lb)
