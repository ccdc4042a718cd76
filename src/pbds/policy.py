"""The multi-task PBDS policy (eq. 7-8) evaluated over a tree of task maps (Appx. B).

In a chart q of the robot manifold M, with task coordinates y_i = f_i(q),

    qdd = (sum_i J_i^T W_i J_i)^+ sum_i J_i^T W_i A_i,
    A_i = g_i^-1 (F_D,i - grad Phi_i) - (Jdot_i + Xi_i) qd,   Xi_i qd = Gamma_i(ydot_i, ydot_i).

The sign of Xi is that of the derivation (Appx. C-III, Sec. IV-C): the task-space geodesic
acceleration is subtracted; eq. 8 as printed has ``- Xi``.

Kinematics are shared through the tree: every node carries the second-order jet of its
coordinates along the robot's motion, (y, ydot, Jdot qd, J) with J = dy/dq, pushed through
each edge map once with nested ``jax.jvp`` (J by one batched jvp over the m columns). A leaf
task then adds J^T W J and J^T W A to the sums. This is forward accumulation of the same
quantities that eq. 16-19 pull up the tree (see ``pbds.tree`` for the pull-up form); both
equal the flat policy, in which every task's map is composed down to the root.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds import checks
from pbds._pytree import pytree, static
from pbds._validate import chart_choice, int_at_least, rcond_value, task_chart_choice
from pbds.checks import (
    CONTACT_DISTANCE,
    MANIFOLD_TOL,
    MAX_VALUE,
    as_arrays,
    check_on_manifold,
    float_pair,
    project_state,
    validate_state,
)

# the compile options live in pbds.compile; the `X as X` names stay importable from here
from pbds.compile import ARM_COMPILE_OPTIONS as ARM_COMPILE_OPTIONS
from pbds.compile import BATCHED_COMPILE_OPTIONS, jit, pack, unpack
from pbds.compile import CPU_COMPILE_OPTIONS as CPU_COMPILE_OPTIONS
from pbds.compile import LOOP_EMITTERS as LOOP_EMITTERS
from pbds.compile import NO_YNN_FUSION as NO_YNN_FUSION
from pbds.compile import SEQUENTIAL_SCHEDULE as SEQUENTIAL_SCHEDULE
from pbds.compile import compile_options as compile_options
from pbds.errors import (
    ConstraintViolationError,
    DomainError,
    IllPosedPolicyError,
    NonFiniteError,
    PBDSError,
    ShapeError,
)
from pbds.fold import Node, check_children, fold, leaves
from pbds.manifolds import Manifold
from pbds.maps.base import Map, push_jet
from pbds.maps.jacobian import Dense, Identity
from pbds.shares import ACTIVE_ROWS, Share, leaf_share, sum_shares
from pbds.shares import leaf_chart_jet as _leaf_chart_jet  # noqa: F401 (pbds.energy reads it)
from pbds.tasks.task import Task

__all__ = [
    "Jet",
    "Node",
    "Policy",
    "PolicyBase",
    "Share",
    "TaskTree",
    "jit",
    "leaf_share",
    "pinv_solve",
    "push",
    "push_jet",
    "sum_shares",
]

Array = jax.Array
Jet = tuple[Array, Array, Array, Any]
"""(y, ydot, Jdot qd, J): position, velocity, second-order term and Jacobian w.r.t. q (an
array in the reference functions, a :class:`pbds.maps.jacobian.Jacobian` in the engine)."""


def push(f: Map, jet: Jet) -> Jet:
    """Push an engine jet (J a :class:`~pbds.maps.jacobian.Jacobian`) through the map f:
    ``f.jet(jet)`` (nested forward mode unless f has a closed form)."""
    return f.jet(jet)


SMALL_SOLVE = 3
"""Up to this size m, :func:`pinv_solve` writes the Cholesky factor and its two triangular
solves out entry by entry (a few fused loops) instead of LAPACK's factorisation and two
triangular-solve kernels (Fig. 5a's 2x2 system, docs/BENCHMARKS.md); larger systems
(an arm's 7x7) would become dozens of kernels that way."""


def _small_cholesky_solve(P: Array, r: Array) -> tuple[Array, Array]:
    """(P^-1 r, diag L) for P = L L^T of size m <= ``SMALL_SOLVE``, written out (NaN where P
    is not positive definite, as ``jnp.linalg.cholesky``)."""
    m = P.shape[0]
    L: list[list[Any]] = [[None] * m for _ in range(m)]
    inv = [None] * m
    for j in range(m):
        L[j][j] = jnp.sqrt(P[j, j] - sum(L[j][k] * L[j][k] for k in range(j)))
        inv[j] = 1.0 / L[j][j]
        for i in range(j + 1, m):
            L[i][j] = (P[i, j] - sum(L[i][k] * L[j][k] for k in range(j))) * inv[j]
    y: list[Any] = [None] * m
    for i in range(m):  # L y = r
        y[i] = (r[i] - sum(L[i][k] * y[k] for k in range(i))) * inv[i]
    x: list[Any] = [None] * m
    for i in reversed(range(m)):  # L^T x = y
        x[i] = (y[i] - sum(L[k][i] * x[k] for k in range(i + 1, m))) * inv[i]
    return jnp.stack(x), jnp.stack([L[j][j] for j in range(m)])


def pinv_solve(P: Array, r: Array, rcond: float = 1e-12) -> tuple[Array, Array]:
    """P^+ r for symmetric PSD P (eq. 7), and an estimate of lambda_min / lambda_max.

    The common, well-posed case is a Cholesky solve (3x cheaper than an eigendecomposition
    here; written out for m <= ``SMALL_SOLVE``); rcond is then estimated as (min diag L /
    max diag L)^2. When P is singular or nearly so, the eigendecomposition gives the
    pseudo-inverse and the exact rcond.
    """
    if P.shape[0] <= SMALL_SOLVE:
        x, d = _small_cholesky_solve(P, r)
        finite = jnp.all(jnp.isfinite(d))
    else:
        L = jnp.linalg.cholesky(P)
        d = jnp.diagonal(L)
        finite = jnp.all(jnp.isfinite(L))
    dmax = jnp.max(d)
    ok = finite & (jnp.min(d) > 1e-6 * dmax)

    def cholesky_branch(_):
        if P.shape[0] <= SMALL_SOLVE:
            return x, (jnp.min(d) / dmax) ** 2
        qdd = jax.scipy.linalg.cho_solve((L, True), r)
        return qdd, (jnp.min(d) / dmax) ** 2

    def eigen_branch(_):
        lam, V = jnp.linalg.eigh(P)
        lam_max = jnp.maximum(lam[-1], 0.0)
        keep = lam > rcond * lam_max
        inv = jnp.where(keep, 1.0 / jnp.where(keep, lam, 1.0), 0.0)
        pos = lam_max > 0
        cond = jnp.where(pos, jnp.maximum(lam[0], 0.0) / jnp.where(pos, lam_max, 1.0), 0.0)
        # a non-finite P (a NaN task value) is not an (A2) failure: its rcond is NaN
        cond = jnp.where(jnp.isnan(lam_max), jnp.nan, cond)
        return V @ (inv * (V.T @ r)), cond

    return jax.lax.cond(ok, cholesky_branch, eigen_branch, None)


class PolicyBase:
    """The interface shared by PBDS policies and the baselines: subclasses provide
    ``manifold``, ``rcond`` and ``chart_acceleration(chart, q, qd[, task_charts])``; this
    gives the root jet, the embedding-coordinate acceleration, the validated public call
    and a compiled closure.
    """

    manifold: Manifold
    rcond: float
    ill_posed_hint = "add a damping task on the whole manifold to regularise the policy"

    def root_jet(self, chart: Any, q: Array, qd: Array) -> Jet:
        """The engine jet of the robot's embedding coordinates along (q, qd) in chart
        ``chart``: the identity Jacobian for a Euclidean robot (never multiplied), the
        chart parametrisation's otherwise."""
        m = self.manifold.dim
        if self.manifold.is_euclidean:  # k = 0 as a NumPy constant (maps.jacobian.is_zero)
            return q, qd, np.zeros(q.shape, q.dtype), Identity(m)
        jet = (q, qd, jnp.zeros_like(q), jnp.eye(m, dtype=q.dtype))
        y, u, k, J = push_jet(lambda p: self.manifold.chart_to_embedding(chart, p), jet)
        return y, u, k, Dense(J)

    def array_root_jet(self, chart: Any, q: Array, qd: Array) -> Jet:
        """:meth:`root_jet` with its Jacobian as an (m, m) array (for :func:`push_jet`)."""
        y, u, k, J = self.root_jet(chart, q, qd)
        return y, u, k, J.dense()

    def chart_acceleration(self, chart: Any, q: Array, qd: Array, task_charts: Any = None):
        raise NotImplementedError

    def chart_acceleration_margin(
        self, chart: Any, q: Array, qd: Array, task_charts: Any = None
    ) -> tuple[Array, Array, Array]:
        """(qdd, rcond, margin): :meth:`chart_acceleration` and the smallest distance of any
        constraint task at q; the default knows none (+inf), :class:`Policy` reads its shares."""
        more = () if task_charts is None else (task_charts,)
        return (*self.chart_acceleration(chart, q, qd, *more), jnp.asarray(jnp.inf))

    def embedding_acceleration(
        self, x: Array, v: Array, chart: Any = None, task_charts: Any = None
    ) -> tuple[Array, Array]:
        """(a, rcond): the acceleration in embedding coordinates of M at (x, v)."""
        a, cond, _ = self.embedding_acceleration_margin(x, v, chart, task_charts)
        return a, cond

    def embedding_acceleration_margin(
        self, x: Array, v: Array, chart: Any = None, task_charts: Any = None
    ) -> tuple[Array, Array, Array]:
        """(a, rcond, margin): :meth:`embedding_acceleration` and the constraint margin of
        :meth:`chart_acceleration_margin` (unused results are dropped by XLA)."""
        M = self.manifold
        c = M.choose_chart(x) if chart is None else chart
        q, qd = M.tangent_to_chart(c, x, v)
        qdd, cond, margin = self.chart_acceleration_margin(c, q, qd, task_charts)
        if M.is_euclidean:
            return qdd, cond, margin
        return M.tangent_to_embedding(c, q, qd, qdd)[2], cond, margin

    def acceleration(
        self, x: Any, v: Any, chart: int | str | None = None, task_charts: Any = None
    ) -> np.ndarray:
        """The acceleration at (x, v), embedding coordinates in and out.

        ``chart`` forces the robot's chart (default: the manifold's choice at x);
        ``task_charts`` forces task charts (one entry per leaf task, None for automatic).
        Raises ShapeError / OffManifoldError / NonFiniteError on bad input or a non-finite
        result (naming the task), IllPosedPolicyError when (A2) fails (the summed metric is
        singular). The checks of the state run inside the same compiled call as the policy
        (one dispatch): the point is projected onto M there and its distance reported.
        """
        M = self.manifold
        x, v = as_arrays(M, x, v)
        if chart is None and task_charts is None:  # the common call: no argument to read
            call = self._checked_call(None, None)
        else:
            c = None if chart is None else M.chart_index(chart_choice(chart))
            call = self._checked_call(c, task_chart_choice(task_charts))
        out = np.asarray(call(np.concatenate((x, v))))
        d = x.shape[0]
        a = out[:d]
        if out[d]:  # every check passed (one flag, computed in the program)
            return a
        cond, dist, res, margin = out[d + 1 :].tolist()
        if not (np.all(np.abs(x) <= MAX_VALUE) and np.all(np.abs(v) <= MAX_VALUE)):
            raise checks.bad_state(x, v)
        check_on_manifold(M, x, v, dist, res)
        if margin <= CONTACT_DISTANCE:
            raise ConstraintViolationError(self.constraint_cause(x, margin))
        if not (np.all(np.abs(a) <= MAX_VALUE) and np.isfinite(cond)):
            raise checks.bad_result(self, x, a, cond)
        if not cond > self.rcond:
            raise IllPosedPolicyError(
                f"(A2) fails at x={x}: the summed metric is singular "
                f"(rcond={cond:.2e}); {self.ill_posed_hint}"
            )
        return a

    def _checked_call(self, chart: Any, task_charts: Any, chunk: int = 0) -> Any:
        """``xv -> (a, rcond, distance, tangent error, flags, margin)`` for
        ``xv = (x, v)`` concatenated (one input array), compiled for this policy's structure
        (one program per tree structure, charts and NumPy leaves, shared by every policy of
        that structure: new JAX-array goals, gains or obstacles do not recompile; NumPy
        leaves, such as barrier exponents, are compile-time constants that fold, as in
        :meth:`jit`); ``chunk`` > 0: the batched form over chunks of that many states, xv
        (B, 2 d). The JAX leaves are packed once per policy object into one flat buffer per
        dtype (:func:`pbds.compile.pack`) and bound to the program: passing the policy
        itself would flatten its tree in Python at every call (measured 65 us on Fig. 5a),
        and every argument of a compiled call costs its dispatch."""
        key = (chart, task_charts, chunk)
        cache = self.__dict__.setdefault("_checked_calls", {})
        call = cache.get(key)
        if call is None:
            leaves, treedef = jax.tree.flatten(self)
            const = tuple(
                (i, leaf.dtype.str, leaf.shape, leaf.tobytes())
                for i, leaf in enumerate(leaves)
                if isinstance(leaf, np.ndarray)
            )
            fixed = {c[0] for c in const}
            buffers, layout = pack([leaf for i, leaf in enumerate(leaves) if i not in fixed])
            program = _checked_program(
                treedef, const, layout, chart is not None, task_charts, chunk
            )
            # a forced robot chart is an argument of the program, not a constant: one
            # program serves every chart (the charts' formulas take a traced index)
            index = jnp.asarray(0 if chart is None else chart, jnp.int32)
            call = cache[key] = functools.partial(program.top(), buffers, index)
        return call

    def nonfinite_cause(self, x: np.ndarray, probes: Any = ()) -> str:
        """A clause naming what made the acceleration at x non-finite (for error messages;
        ``probes``: nearby states to look at too, e.g. where a rollout step went); the
        default knows nothing more."""
        return ""

    def constraint_cause(self, x: np.ndarray, margin: float) -> str:
        """The message of a state on or inside a constraint (``margin``: the smallest
        constraint distance at x); the default names no task."""
        return f"the state x={x} is on or inside a constraint (distance {margin:.3g})"

    def batched_acceleration(
        self, x: Any, v: Any, chunk: int = 16, workers: int | None = None
    ) -> np.ndarray:
        """Accelerations (B, d) at B states (x, v of shape (B, d)), embedding coordinates,
        validated like :meth:`acceleration` (the first bad state is named in the error).

        One compiled program (``BATCHED_COMPILE_OPTIONS``) maps the policy over chunks of
        ``chunk`` states (:func:`pbds.batch.chunked`) and runs on ``workers`` threads at once
        (default: one per usable CPU, :func:`pbds.batch.on_threads`). The default chunk was
        measured on the public Panda policy of ``pbds.bench.panda_public`` (1024 states, one
        worker, CPU time, a loaded machine): chunks of 1, 4, 8, 16, 32, 64 states gave 19.0k,
        20.5k, 22.5k, 22.7k, 21.8k, 20.7k evals/s (with the row selection of
        :mod:`pbds.shares`, whose branch is chosen once per chunk)."""
        from pbds import batch, realtime

        M = self.manifold
        d = M.embed_dim
        X, V = float_pair(x, v, "batched_acceleration needs arrays of states")
        if X.ndim != 2 or X.shape != V.shape or X.shape[1] != d or X.shape[0] == 0:
            raise ShapeError(
                f"batched_acceleration needs x, v of shape (B, {d}) with B >= 1, got "
                f"{X.shape} and {V.shape}"
            )
        if not (isinstance(chunk, (int, np.integer)) and chunk >= 1):
            raise DomainError(f"chunk must be an integer >= 1, got {chunk!r}")
        fn = self._checked_call(None, None, int(chunk))
        n = realtime.usable_cpus() if workers is None else int_at_least(workers, "workers", 1)
        XV = np.concatenate((X, V), axis=1)
        out = np.asarray(batch.on_threads(fn, (XV,), n, min_states=chunk))
        bad = out[:, d] != 1.0
        if np.any(bad):
            i = int(np.argmax(bad))
            try:  # the single-state call says what is wrong
                self.acceleration(X[i], V[i])
            except PBDSError as e:
                raise type(e)(f"state {i} of the batch: {e}") from None
            raise NonFiniteError(f"state {i} of the batch: the batched call failed there")
        return out[:, :d]

    def jit(self, chart: int | str | None = None):
        """A compiled ``(x, v) -> a`` closure for control loops (no validation)."""
        c = None if chart is None else self.manifold.chart_index(chart)
        return jit(lambda x, v: self.embedding_acceleration(x, v, c)[0])


@pytree
class Policy(PolicyBase):
    """A multi-task PBDS policy on ``manifold`` (eq. 7-8).

    ``tasks`` is a list of ``Task`` (a flat policy) and/or ``Node`` (a computational tree,
    Appx. B); each child's map takes the embedding coordinates of its parent. Points and
    velocities cross the public methods in embedding coordinates of M.

    Evaluation (the engine): one :func:`pbds.fold.fold` over the tree pushes the jet of the
    robot's coordinates through every node's map once (``Map.jet``: closed forms where a map
    has one, a structured Jacobian where its children can read it) and gives each leaf's
    :class:`Share`; diagonal-weight shares are stacked into one Gram product
    (:func:`sum_shares`), in which a family's rows are formed only for its members of
    non-zero weight while at most ``active_rows`` of them are (every row otherwise; the same
    result either way, :mod:`pbds.shares`). ``active_rows=None`` forms every row always (no
    selection: faster where families are small or often live, e.g. the mug scene).
    """

    manifold: Manifold = static()
    children: tuple[Any, ...]
    rcond: float = static(default=1e-10)
    active_rows: int | None = static(default=ACTIVE_ROWS)

    def __init__(
        self,
        manifold: Manifold,
        tasks: Sequence[Any],
        rcond: float = 1e-10,
        active_rows: int | None = ACTIVE_ROWS,
    ) -> None:
        if not isinstance(manifold, Manifold):
            raise DomainError(f"Policy needs a Manifold, got {type(manifold).__name__}")
        if isinstance(tasks, (Task, Node)):
            tasks = [tasks]
        if tasks is None or isinstance(tasks, (str, bytes)) or not isinstance(tasks, Sequence):
            raise DomainError(
                f"Policy needs a list of tasks (Task or Node), got {type(tasks).__name__}"
            )
        children = tuple(tasks)
        check_children(children, manifold.embed_dim, f"Policy on {manifold!r}")
        rc = rcond_value(rcond)
        object.__setattr__(self, "manifold", manifold)
        object.__setattr__(self, "children", children)
        object.__setattr__(self, "rcond", rc)
        rows = None if active_rows is None else int_at_least(active_rows, "active_rows", 1)
        object.__setattr__(self, "active_rows", rows)

    @property
    def tasks(self) -> list[Task]:
        """The leaf tasks, depth first."""
        return leaves(self.children)

    # -- pure, jit-able core (chart coordinates) -------------------------------------------
    def shares(
        self,
        chart: Any,
        q: Array,
        qd: Array,
        task_charts: Any = None,
        pushed: Mapping[str, Jet] | None = None,
    ) -> list[Share]:
        """Every leaf's :class:`Share` at (q, qd) in chart ``chart`` of M, depth first.

        ``task_charts``: one chart per leaf task (None: automatic); ``pushed``: engine jets
        already pushed through the maps of the nodes of these names (e.g. a kinematics jet a
        controller computed for its own use), used instead of pushing again.
        """
        n = len(self.tasks)
        if task_charts is None or isinstance(task_charts, (str, int)):
            task_charts = (task_charts,) * n  # one chart (or automatic) for every task
        elif len(task_charts) != n:
            raise DomainError(f"task_charts needs {n} entries, got {len(task_charts)}")
        charts = iter(task_charts)
        pushed = {} if pushed is None else pushed

        def chart_of(task: Task) -> Any:
            c = next(charts)
            return None if c is None else task.manifold.chart_index(c)

        def edge(node: Node, jet: Jet) -> Jet:
            if node.name in pushed:
                return pushed[node.name]
            with jax.named_scope(node.name):
                return node.map.jet(jet)

        def leaf(task: Task, jet: Jet) -> Share:
            with jax.named_scope(task.name):  # names the task's kernels in profiles
                return leaf_share(task, jet, chart_of(task))

        return fold(self.children, self.root_jet(chart, q, qd), edge, leaf)

    def chart_terms(
        self,
        chart: Any,
        q: Array,
        qd: Array,
        task_charts: Any = None,
        pushed: Mapping[str, Jet] | None = None,
    ) -> tuple[Array, Array]:
        """(P, r) = (sum J^T W J, sum J^T W A) in chart ``chart`` of M (see :meth:`shares`)."""
        P, r, _, _ = sum_shares(
            self.shares(chart, q, qd, task_charts, pushed), self.manifold.dim, self.active_rows
        )
        return P, r

    def chart_acceleration(
        self, chart: Any, q: Array, qd: Array, task_charts: Any = None
    ) -> tuple[Array, Array]:
        """(qdd, rcond) in chart coordinates; rcond estimates lambda_min / lambda_max of P."""
        return self.chart_acceleration_margin(chart, q, qd, task_charts)[:2]

    def chart_acceleration_margin(
        self, chart: Any, q: Array, qd: Array, task_charts: Any = None
    ) -> tuple[Array, Array, Array]:
        """:meth:`chart_acceleration` and the smallest constraint distance, from one fold."""
        shares = self.shares(chart, q, qd, task_charts)
        P, r, _, _ = sum_shares(shares, self.manifold.dim, self.active_rows)
        return (*pinv_solve(P, r), checks.constraint_margin(shares))

    def chart_lyapunov(self, chart: Any, q: Array, qd: Array) -> tuple[Array, Array]:
        """Eq. 9 split as (V of all non-barrier tasks, log of the barrier tasks' kinetic energy)."""
        _, _, V, log_barrier = sum_shares(self.shares(chart, q, qd), self.manifold.dim)
        return V, log_barrier

    def nonfinite_cause(self, x: np.ndarray, probes: Any = ()) -> str:
        """Names the first leaf task whose map value at x (or at a probe) is non-finite."""
        return checks.nonfinite_task(self, x, probes)

    def constraint_cause(self, x: np.ndarray, margin: float) -> str:
        """Names the first constraint task (and member) at distance <= ``CONTACT_DISTANCE``
        from x."""
        return checks.violated_constraint(self, x) or super().constraint_cause(x, margin)

    # -- validated public API --------------------------------------------------------------
    def lyapunov(self, x: Any, v: Any, chart: int | str | None = None) -> tuple[float, float]:
        """(V, log_barrier) of eq. 9 at (x, v); see ``chart_lyapunov``."""
        x, v = validate_state(self.manifold, x, v)
        M = self.manifold
        c = M.choose_chart(x) if chart is None else M.chart_index(chart_choice(chart))
        checks.check_constraints(self, x)
        q, qd = M.tangent_to_chart(c, x, v)
        V, lb = _jit_lyapunov(self, c, q, qd)
        return float(V), float(lb)


def TaskTree(manifold: Manifold, children: Sequence[Any], rcond: float = 1e-10) -> Policy:
    """A policy whose children include intermediate ``Node``s (Appx. B computational tree)."""
    return Policy(manifold, children, rcond)


@functools.lru_cache(maxsize=64)
def _checked_program(
    treedef: Any, const: tuple, layout: tuple, forced: bool, task_charts: Any, chunk: int
) -> Any:
    """The compiled validated call of every policy with this tree structure, these
    constant (NumPy) leaves ``const`` ((index, dtype, shape, bytes) each) and JAX leaves
    packed as ``layout`` (:func:`pbds.compile.pack`): ``(buffers, robot chart index, xv) ->
    packed result`` (see ``PolicyBase._checked_call``; the index is read only when
    ``forced``)."""
    fixed = {i: np.frombuffer(b, dtype=d).reshape(shape) for i, d, shape, b in const}

    def one(buffers: tuple[Array, ...], index: Array, xv: Array) -> Array:
        it = iter(unpack(buffers, layout))
        full = [fixed[i] if i in fixed else next(it) for i in range(treedef.num_leaves)]
        policy = jax.tree.unflatten(treedef, full)
        chart = index if forced else None
        return _checked_acceleration(policy, xv, chart, task_charts)

    if chunk == 0:
        return jit(one)
    from pbds import batch

    def many(buffers: tuple[Array, ...], index: Array, XV: Array) -> Array:
        return batch.chunked(lambda xv: one(buffers, index, xv), chunk)(XV)

    return jit(many, options=BATCHED_COMPILE_OPTIONS)


def _checked_acceleration(policy: PolicyBase, xv, chart, task_charts):
    """(a, ok, rcond, distance of x from M, relative tangent error of v, margin) in one
    vector at ``xv = (x, v)``, ``ok`` = 1 when every check passes (inputs and outputs finite
    and within ``MAX_VALUE``, x on M, v tangent, no constraint reached, (A2)): the caller then
    reads no other entry, and on failure tells which check failed (finiteness in NumPy).
    The state is projected onto M (and v onto its tangent space) before the policy runs."""
    M = policy.manifold
    d = xv.shape[-1] // 2
    x, v = xv[:d], xv[d:]
    xp, vp, dist, res = project_state(M, x, v)
    a, cond, margin = policy.embedding_acceleration_margin(xp, vp, chart, task_charts)
    # every slack must be >= 0; a comparison with NaN is false, so the one reduction checks
    # finiteness too (MAX_VALUE - |.| < 0 for inf, NaN for NaN); margin and rcond must be > 0
    slack = jnp.concatenate(
        [
            MAX_VALUE - jnp.abs(xv),
            MAX_VALUE - jnp.abs(a),
            jnp.stack([MANIFOLD_TOL - dist, MANIFOLD_TOL - res]),
        ]
    )
    ok = jnp.all(slack >= 0.0) & (margin > CONTACT_DISTANCE) & (cond > policy.rcond)
    flags = jnp.stack([ok.astype(a.dtype), cond, dist, res, margin])
    return jnp.concatenate([a, flags])


@jit
def _jit_lyapunov(policy: Policy, chart, q, qd):
    return policy.chart_lyapunov(chart, q, qd)
