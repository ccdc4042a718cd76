"""The task: (map, behaviour metric, potential, dissipative forces, weight pseudometric).

One concrete class, ``Task``; ``Attractor``, ``Damping``, ``Obstacle`` and ``JointLimit``
are constructors that fill its fields with the defaults of Appx. A-IV. A task evaluates its
acceleration terms in a chart of its task manifold N; components given in embedding
coordinates are pulled back through that chart here (eq. 15), once, for every task type.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds._pytree import pytree, static
from pbds._validate import float_array, real_scalar
from pbds.errors import DomainError, NonFiniteError, ShapeError
from pbds.manifolds import Manifold
from pbds.maps.base import Map
from pbds.maps.library import JointLimitDistances
from pbds.tasks.components import (
    MAX_WEIGHT,
    STIFFNESS_REF,
    BarrierMetric,
    BarrierWeight,
    ConstantMetric,
    ConstantWeight,
    Dissipation,
    Force,
    FunctionMetric,
    FunctionWeight,
    IdentityMetric,
    LinearDamping,
    Metric,
    MetricWeight,
    Potential,
    SmoothToggleWeight,
    ToggleWeight,
    Weight,
    geodesic_term,
    stiffness_reference,
)
from pbds.tasks.components import _gain as _check_gain

__all__ = ["Attractor", "Damping", "JointLimit", "Obstacle", "Task"]

Array = jax.Array


def _coerce(value: Any, kind: type, default: Callable, function: type, constant: type) -> Any:
    """A component field from what a user passes: None -> ``default()``, a ``kind`` as is,
    a callable -> ``function(value)``, anything else (an array) -> ``constant(value)``."""
    if value is None:
        return default()
    if isinstance(value, kind):
        return value
    return function(value) if callable(value) else constant(value)


def _as_metric(metric: Any) -> Metric:
    return _coerce(metric, Metric, IdentityMetric, FunctionMetric, ConstantMetric)


def as_weight(weight: Any) -> Weight:
    """A task's weight field: None or "metric" -> MetricWeight, a Weight as is, a callable
    -> FunctionWeight, a number or matrix -> ConstantWeight."""
    if isinstance(weight, str) and weight == "metric":
        weight = None
    return _coerce(weight, Weight, MetricWeight, FunctionWeight, ConstantWeight)


def _as_component(value: Any, kind: type, wrap: type, what: str, where: str, call: str) -> Any:
    """``value`` as a ``kind`` (None stays None; a plain callable is wrapped in ``wrap``)."""
    if value is None or isinstance(value, kind):
        return value
    if not callable(value):
        raise DomainError(f"{where}: {what} must be a callable {call}, got {type(value).__name__}")
    return wrap(value)


def as_potential(potential: Any, where: str, call: str) -> Potential | None:
    """A task's potential field: a Potential, a callable (wrapped) or None; ``where`` and
    ``call`` (the expected signature) name it in the DomainError for anything else."""
    return _as_component(potential, Potential, Potential, "potential", where, call)


def as_dissipation(dissipation: Any, where: str, call: str) -> Force | None:
    """A task's dissipation field: a Force, a callable (wrapped in Dissipation) or None."""
    return _as_component(dissipation, Force, Dissipation, "dissipation", where, call)


_TASK_FIELDS = ("map", "metric", "potential", "dissipation", "weight", "name")


@pytree
class TaskFields:
    """What every task class shares (``Task``, ``pbds.tangent.TangentTask``): the fields
    map, metric, potential, dissipation, weight, name, one validating constructor (the
    dataclass ``__init__``; ``__post_init__`` checks the map, then the class's
    :meth:`_components` coerces and checks the rest), and the task manifold and family
    size read from the map."""

    # annotated as the constructor takes them; stored as coerced by ``_components``
    map: Map
    metric: Any = None
    potential: Any = None
    dissipation: Any = None
    weight: Any = None
    name: str = static(default="task")

    _noun = "task"
    """Names the class in the DomainError for a map that is not a pbds map."""

    def __post_init__(self) -> None:
        if not isinstance(self.map, Map):
            raise DomainError(f"a {self._noun} needs a pbds map, got {type(self.map).__name__}")
        fields = self._components(*(getattr(self, k) for k in _TASK_FIELDS))
        for k, v in zip(_TASK_FIELDS, fields, strict=True):
            object.__setattr__(self, k, v)

    def _components(
        self, map: Map, metric: Any, potential: Any, dissipation: Any, weight: Any, name: Any
    ) -> tuple:
        """The six fields as stored, from what the user passed (coerced and checked)."""
        raise NotImplementedError

    @property
    def manifold(self) -> Manifold:
        """N, the codomain of the task map."""
        return self.map.codomain

    @property
    def batch(self) -> int | None:
        """K of a family of task maps (None for a single map)."""
        return self.map.batch


@pytree
class Task(TaskFields):
    """A PBDS task on the task manifold ``map.codomain`` (Sec. III, Table I).

    Fields: ``map`` (f: parent -> N, or a family of K such maps), ``metric`` (behaviour
    metric g), ``potential`` (Phi, or None), ``dissipation`` (F_D, or None) and ``weight``
    (operative block w^a of the weight pseudometric). Components accept objects from
    ``pbds.tasks.components`` or, for convenience, plain callables/arrays (in embedding
    coordinates of N).
    """

    def _components(self, map, metric, potential, dissipation, weight, name) -> tuple:
        name = _check_name(name)
        if isinstance(metric, str):
            raise DomainError(
                f"task {name!r}: metric must be a Metric, a callable or a matrix, got {metric!r}"
            )
        if isinstance(weight, str) and weight != "metric":
            raise DomainError(
                f"task {name!r}: weight must be 'metric', a Weight, a callable or a matrix, "
                f"got {weight!r}"
            )
        metric = _as_metric(metric)
        weight = as_weight(weight)
        potential = as_potential(potential, f"task {name!r}", "y -> scalar")
        dissipation = as_dissipation(dissipation, f"task {name!r}", "(y, ydot) -> force")
        if isinstance(weight, MetricWeight) and metric.is_barrier:
            raise DomainError(
                "a barrier metric cannot be its own weight (it overflows); use a toggle weight"
            )
        if metric.is_barrier and map.codomain.dim != 1:
            raise DomainError("barrier metrics are defined on 1-D task manifolds (distances)")
        _check_components(map.codomain, metric, potential, dissipation, weight, name)
        return map, metric, potential, dissipation, weight, name

    # -- chart representations (eq. 15) ----------------------------------------------------
    def _pulled(self, coords: str) -> bool:
        return coords == "embedding" and not self.manifold.is_euclidean

    def _chart_metric(self, chart: Any) -> tuple[Callable, Callable, Callable, Callable]:
        """(matrix, solve, geodesic, kinetic) of the metric in chart ``chart`` of N."""
        m = self.metric
        if not self._pulled(m.coords):
            return m.matrix, m.solve, m.geodesic, m.kinetic
        N = self.manifold

        def psi(y):
            return N.chart_to_embedding(chart, y)

        def matrix(y):
            J = jax.jacfwd(psi)(y)
            return J.T @ m.matrix(psi(y)) @ J

        def solve(y, f):
            return jnp.linalg.solve(matrix(y), f)

        def geodesic(y, ydot):
            if not m.is_constant:
                return geodesic_term(matrix, y, ydot)
            # Constant ambient metric: Gamma_h,ij = J_h^T gbar d_i d_j psi.
            x = psi(y)
            J = jax.jacfwd(psi)(y)
            _, hess = jax.jvp(lambda z: jax.jvp(psi, (z,), (ydot,))[1], (y,), (ydot,))
            G = m.matrix(x)
            return jnp.linalg.solve(J.T @ G @ J, J.T @ (G @ hess))

        def kinetic(y, ydot):
            x, xdot = jax.jvp(psi, (y,), (ydot,))
            return m.kinetic(x, xdot)

        return matrix, solve, geodesic, kinetic

    def _chart_tangent(self, chart: Any, y: Array, ydot: Array) -> tuple[Array, Array, Array]:
        N = self.manifold
        J = jax.jacfwd(lambda z: N.chart_to_embedding(chart, z))(y)
        return N.chart_to_embedding(chart, y), J @ ydot, J

    @property
    def extrinsic(self) -> bool:
        """True when the task can be evaluated in embedding coordinates without any chart.

        Two cases, both for a non-Euclidean N with metric, potential and forces given in
        embedding coordinates (e.g. the round-metric damping of S^2, Frobenius attractors on
        SO(3)); with the ambient jet (xbar, xbardot, kbar, Jbar) of the task point (Jbar's
        columns tangent to N), psi a chart's parametrisation and F = Fbar - grad Phibar:

        - a constant metric G with weight = metric: J^T W J = Jbar^T G Jbar and
          J^T W (a - Jdot qd) = Jbar^T (F - G kbar), since Jpsi g^-1 Jpsi^T G is the
          G-orthogonal projection onto T N and Jpsi (Gamma(ydot, ydot) + Jdot qd) the
          projection of kbar (eq. 15 with eq. 20);
        - the identity metric (the round metric) with any weight W given in embedding
          coordinates: J^T W J = Jbar^T W Jbar and J^T W (a - Jdot qd) = Jbar^T W Pi (F - kbar),
          Pi the orthogonal projection onto T N (the same identities with G = I).
        """
        if self.manifold.is_euclidean:
            return False
        m = self.metric
        if not (m.is_constant and m.coords == "embedding"):
            return False
        parts = (self.potential, self.dissipation)
        if not all(c is None or c.coords == "embedding" for c in parts):
            return False
        if isinstance(self.weight, MetricWeight):
            return True
        return m.is_identity and self.weight.coords == "embedding"

    def extrinsic_terms(self, x: Array, xdot: Array, k: Array) -> tuple[Array, Array]:
        """(W, b) in embedding coordinates, with J^T W J and J^T W b the task's contribution
        for its ambient Jacobian J (see :attr:`extrinsic`): W = G, b = G^-1 F - kbar for a
        weight equal to the metric, W = w(xbar, xbardot), b = Pi (F - kbar) otherwise."""
        force = jnp.zeros_like(x)
        if self.dissipation is not None:
            force = force + self.dissipation(x, xdot)
        if self.potential is not None:
            force = force - jax.grad(self.potential)(x)
        if isinstance(self.weight, MetricWeight):
            return self.metric.matrix(x), self.metric.solve(x, force) - k
        return self.weight(x, xdot), self.manifold.project_tangent(x, force - k)

    def extrinsic_energy(self, x: Array, xdot: Array) -> tuple[Array, Array]:
        """(kinetic, potential) of eq. 9 from the ambient state (see :attr:`extrinsic`)."""
        pot = jnp.zeros(()) if self.potential is None else self.potential(x)
        return self.metric.kinetic(x, xdot), pot

    @property
    def diagonal_weight(self) -> bool:
        """True when the weight matrix is diagonal in the coordinates the engine evaluates
        the task in (its own for a Euclidean task, the embedding's for an extrinsic one):
        one-dimensional tasks, and weights that say so (``Weight.is_diagonal``)."""
        if not (self.manifold.is_euclidean or self.extrinsic):
            return False
        return self.manifold.embed_dim == 1 or self.weight.is_diagonal(self.metric)

    def terms(self, chart: Any, y: Array, ydot: Array) -> tuple[Array, Array]:
        """(W, a) in chart coordinates of N for one task (not a family).

        W = w^a(y, ydot) (n, n); a = g^-1 (F_D - grad Phi) - Gamma(ydot, ydot) (n,), i.e.
        A_i of eq. 8 without the -Jdot qdot term (added by the policy).
        """
        matrix, solve, geodesic, _ = self._chart_metric(chart)
        n = y.shape[-1]
        need_embed = any(
            c is not None and self._pulled(c.coords)
            for c in (self.potential, self.dissipation, self.weight)
        )
        if need_embed:
            x, xdot, J = self._chart_tangent(chart, y, ydot)
        force = jnp.zeros(n)
        if self.dissipation is not None:
            if self._pulled(self.dissipation.coords):
                force = force + J.T @ self.dissipation(x, xdot)
            else:
                force = force + self.dissipation(y, ydot)
        if self.potential is not None:
            if self._pulled(self.potential.coords):
                N = self.manifold
                grad = jax.grad(lambda z: self.potential(N.chart_to_embedding(chart, z)))(y)
            else:
                grad = jax.grad(self.potential)(y)
            force = force - grad
        has_force = self.dissipation is not None or self.potential is not None
        a = -geodesic(y, ydot)
        if has_force:
            a = a + solve(y, force)
        w = self.weight
        if isinstance(w, MetricWeight):
            W = matrix(y)
        elif self._pulled(w.coords):
            W = J.T @ w(x, xdot) @ J
        else:
            W = w(y, ydot)
        return W, a

    def energy(self, chart: Any, y: Array, ydot: Array) -> tuple[Array, Array]:
        """(kinetic, potential) terms of eq. 9 for this task; barrier kinetic as a logarithm."""
        if self.metric.is_barrier:
            kin = self.metric.log_kinetic(y, ydot)
        else:
            kin = self._chart_metric(chart)[3](y, ydot)
        pot = jnp.zeros(())
        if self.potential is not None:
            if self._pulled(self.potential.coords):
                pot = self.potential(self.manifold.chart_to_embedding(chart, y))
            else:
                pot = self.potential(y)
        return kin, pot


# -- constructors (Appx. A-IV defaults) ----------------------------------------------------
def Attractor(
    map: Map,
    potential: Any,
    metric: Any = None,
    weight: Any = None,
    dissipation: Any = None,
    name: str = "attractor",
) -> Task:
    """Attraction by a potential Phi on N; identity metric and weight, no dissipation."""
    if potential is None:
        raise DomainError("an Attractor needs a potential")
    return Task(map, metric, potential, dissipation, weight, name)


def Damping(
    map: Map, gain: Any = 1.0, metric: Any = None, weight: Any = None, name: str = "damping"
) -> Task:
    """Strict dissipation F_D = -gain * v (embedding coordinates of N), zero potential.

    Metric and weight default to the manifold's default metric: the identity in embedding
    coordinates (the round metric on spheres, the Frobenius metric on SO(3)).
    """
    if not isinstance(gain, Force):
        gain = LinearDamping(_check_gain(gain, f"Damping {name!r}: gain", definite=True))
    return Task(map, metric, None, gain, weight, name)


def Obstacle(
    map: Map,
    barrier: tuple[float, float] = (2.0, 2.0),
    beta: float = np.inf,
    weight: str | Weight = "toggle",
    smooth_width: tuple[float, float] = (0.05, 0.1),
    name: str = "obstacle",
    stiffness: float = STIFFNESS_REF,
    max_weight: float = MAX_WEIGHT,
) -> Task:
    """Metric-based constraint on a distance map x > 0 (eq. 12-13).

    g = exp(a / (b x^b)) with ``barrier=(a, b)``, zero potential and dissipation. The weight
    is eq. 13's toggle (``weight="toggle"``: on while xdot < 0 and x < beta) or its C1 variant
    (``"smooth"``, widths ``smooth_width = (velocity width, distance width)``), multiplied by
    the stiffness bound ``min(1 + G(x) / G_ref, max_weight)`` with G = a / (2 x^(b+1)) and
    ``G_ref = stiffness_reference(a, b, stiffness)`` (:class:`BarrierWeight`): ~1 far from the
    surface, growing with the barrier's Christoffel symbol near it, which keeps a robot pressed
    into a notch or pocket integrable (see ``pbds.safe``). ``stiffness=np.inf`` gives the
    paper's weight exactly (``ToggleWeight`` / ``SmoothToggleWeight``). A ``Weight`` instance
    as ``weight`` is used as given.
    """
    if not isinstance(map, Map):
        raise DomainError(f"Obstacle needs a pbds map, got {type(map).__name__}")
    if map.codomain.dim != 1:
        raise DomainError("Obstacle needs a distance map (1-D task manifold)")
    name = _check_name(name)
    a, b = _barrier_pair(barrier, f"Obstacle {name!r}: barrier")
    metric = BarrierMetric(a, b)  # validates the ranges of a, b
    beta = real_scalar(beta, f"Obstacle {name!r}: activation distance beta", allow_inf=True)
    stiffness = real_scalar(stiffness, f"Obstacle {name!r}: stiffness", allow_inf=True)
    if isinstance(weight, Weight):
        return Task(map, metric, None, None, weight, name)
    if not (isinstance(weight, str) and weight in ("toggle", "smooth")):
        raise DomainError(f"weight must be 'toggle', 'smooth' or a Weight, got {weight!r}")
    sw = float_array(smooth_width, f"Obstacle {name!r}: smooth_width")
    if sw.shape != (2,):
        raise ShapeError(
            f"Obstacle {name!r}: smooth_width must be a pair (velocity width, distance width), "
            f"got shape {sw.shape}"
        )
    vw, xw = float(sw[0]), float(sw[1])
    if weight == "smooth" and not (vw > 0 and xw > 0):
        raise DomainError("smooth_width entries must be > 0")
    max_weight = real_scalar(max_weight, f"Obstacle {name!r}: max_weight", allow_inf=True, low=1.0)
    beta_ = jnp.asarray(float(beta))
    if stiffness == np.inf:  # the paper's weight, exactly
        if weight == "toggle":
            return Task(map, metric, None, None, ToggleWeight(beta_), name)
        w = SmoothToggleWeight(beta_, jnp.asarray(vw), jnp.asarray(xw))
        return Task(map, metric, None, None, w, name)
    g_ref = stiffness_reference(a, b, stiffness)  # validates stiffness
    w = BarrierWeight(
        *(_scalar(v) for v in (a, b, beta, g_ref, max_weight, vw, xw)),
        smooth=weight == "smooth",
    )
    return Task(map, metric, None, None, w, name)


def _scalar(v: float) -> np.ndarray:
    """A 0-d NumPy leaf: constant-folded where a compiled policy closes over it (so integer
    barrier exponents become products, ``pbds.tasks.components.power``)."""
    return np.asarray(float(v))


def JointLimit(
    lower: Any,
    upper: Any = None,
    barrier: tuple[float, float] = (0.1, 2.0),
    beta: float = np.inf,
    weight: str | Weight = "toggle",
    name: str = "joint_limits",
    stiffness: float = STIFFNESS_REF,
) -> Task:
    """Metric-based joint limits on both sides: a family of 2n distances q - lo, hi - q.

    ``JointLimit(lower, upper, ...)`` with two (n,) arrays, or ``JointLimit(limits, ...)``
    with one pair ``(lower, upper)`` such as ``robot.joint_limits`` (``upper`` left out;
    pass ``barrier`` and the rest by keyword then). Weighted as ``Obstacle``
    (stiffness-bounded by default; ``stiffness=np.inf`` for eq. 13).
    """
    if upper is None:
        lower, upper = _limit_pair(lower)
    return Obstacle(
        JointLimitDistances(lower, upper), barrier, beta, weight, name=name, stiffness=stiffness
    )


# -- construction-time validation helpers ----------------------------------------------------
def _limit_pair(limits: Any) -> tuple[Any, Any]:
    """``(lower, upper)`` from one argument holding both (``robot.joint_limits``)."""
    if isinstance(limits, (str, bytes)) or limits is None:
        raise DomainError(f"JointLimit needs lower and upper limits, got {limits!r}")
    try:
        items = list(limits)
    except TypeError as exc:
        raise DomainError(
            f"JointLimit needs lower and upper limits (or one pair such as "
            f"robot.joint_limits), got {limits!r}"
        ) from exc
    if len(items) != 2:
        raise ShapeError(
            "JointLimit with one argument needs the pair (lower, upper) such as "
            f"robot.joint_limits, got {len(items)} entries; or pass lower and upper"
        )
    return items[0], items[1]


def _check_name(name: Any) -> str:
    if not isinstance(name, str):
        raise DomainError(f"a task name must be a string, got {name!r}")
    return name


def _barrier_pair(barrier: Any, what: str) -> tuple[float, float]:
    """(a, b) from a pair of real numbers (DomainError/ShapeError naming ``what``)."""
    if isinstance(barrier, (str, bytes)) or barrier is None:
        raise DomainError(f"{what} must be a pair (a, b) of numbers, got {barrier!r}")
    try:
        items = list(barrier)
    except TypeError as exc:
        raise DomainError(f"{what} must be a pair (a, b) of numbers, got {barrier!r}") from exc
    if len(items) != 2:
        raise DomainError(f"{what} must be a pair (a, b) of numbers, got {barrier!r}")
    return real_scalar(items[0], f"{what} a"), real_scalar(items[1], f"{what} b")


def _dim_in(N: Manifold, coords: str) -> int:
    """Size of a component's argument: N's embedding dimension or its chart dimension."""
    return N.embed_dim if coords == "embedding" else N.dim


def _sample_points(N: Manifold, coords: str) -> list[np.ndarray]:
    """Representative points of N (chart 0, away from its origin first) in ``coords``."""
    d = N.dim
    charts = [0.3 + 0.1 * np.arange(d), np.zeros(d), -(0.2 + 0.05 * np.arange(d))]
    if coords != "embedding":
        return charts
    with jax.ensure_compile_time_eval():  # concrete even when a task is built under a trace
        return [np.asarray(N.chart_to_embedding(0, jnp.asarray(p)), np.float64) for p in charts]


_TRACE_ERRORS = (
    jax.errors.TracerArrayConversionError,
    jax.errors.ConcretizationTypeError,
    jax.errors.TracerBoolConversionError,
)


def _check_potential(N: Manifold, potential: Potential, name: str) -> None:
    """Evaluate the potential on representative points of N: a finite scalar somewhere."""
    fn = potential.fn if type(potential) is Potential else potential
    pts = _sample_points(N, potential.coords)
    where = f"task {name!r}: the potential"
    values = []
    for y in pts:
        try:
            with jax.ensure_compile_time_eval():
                out = fn(jnp.asarray(y))
        except Exception as exc:
            raise ShapeError(
                f"{where} fails on a point of shape {y.shape} of {N!r} "
                f"({potential.coords} coordinates): {type(exc).__name__}: {exc}"
            ) from exc
        shape = tuple(np.shape(out))
        if shape not in ((), (1,)):
            raise ShapeError(f"{where} must return a scalar (shape () or (1,)), got shape {shape}")
        try:
            values.append(float(np.asarray(out).reshape(())))
        except _TRACE_ERRORS:  # built inside a trace (closes over traced values): shape only
            return
        except (TypeError, ValueError) as exc:
            raise ShapeError(f"{where} must return a real scalar, got {out!r}") from exc
        if np.isfinite(values[-1]):
            return
    raise NonFiniteError(
        f"{where} is not finite on any representative point of {N!r} (values {values})"
    )


def _check_abstract(
    fn: Callable, args: tuple[int, ...], want: tuple[tuple[int, ...], ...], what: str
) -> None:
    """Trace ``fn`` on float64 arguments of sizes ``args`` (no evaluation): output in ``want``."""
    specs = [jax.ShapeDtypeStruct((n,), jnp.float64) for n in args]
    try:
        out = jax.eval_shape(fn, *specs)
    except Exception as exc:
        raise ShapeError(
            f"{what} fails on arguments of shape {[(n,) for n in args]}: "
            f"{type(exc).__name__}: {exc}"
        ) from exc
    shape = getattr(out, "shape", None)
    if shape not in want:
        raise ShapeError(f"{what} must return shape {' or '.join(map(str, want))}, got {shape}")


def _check_shape(where: str, what: str, shape: tuple, allowed: tuple, N: Manifold, coords: str):
    """ShapeError naming the task unless ``shape`` is one of ``allowed`` (() = a scalar)."""
    if shape not in allowed:
        text = " or ".join("a scalar" if s == () else str(s) for s in allowed)
        raise ShapeError(
            f"{where}: {what} must be {text} on {N!r} ({coords} coordinates), got shape {shape}"
        )


def _check_components(
    N: Manifold,
    metric: Metric,
    potential: Potential | None,
    dissipation: Force | None,
    weight: Weight,
    name: str,
) -> None:
    """Shapes of the components against the task manifold N (ShapeError naming the task)."""
    where = f"task {name!r}"
    if isinstance(metric, (ConstantMetric, FunctionMetric)):
        n = _dim_in(N, metric.coords)
        if isinstance(metric, ConstantMetric):
            _check_shape(where, "metric", metric.G.shape, ((n, n),), N, metric.coords)
        else:
            _check_abstract(metric.fn, (n,), ((n, n),), f"{where}: the metric function")
    if isinstance(weight, (ConstantWeight, FunctionWeight)):
        n = _dim_in(N, weight.coords)
        if isinstance(weight, FunctionWeight):
            _check_abstract(weight.fn, (n, n), ((n, n),), f"{where}: the weight function")
        elif weight.W.ndim == 2:
            _check_shape(where, "weight", weight.W.shape, ((), (n, n)), N, weight.coords)
    if isinstance(dissipation, (LinearDamping, Dissipation)):
        n = _dim_in(N, dissipation.coords)
        if isinstance(dissipation, LinearDamping):
            allowed = ((), (n,), (n, n))
            _check_shape(
                where, "damping gain", dissipation.gain.shape, allowed, N, dissipation.coords
            )
        else:
            want = ((n,), (), (1,)) if n == 1 else ((n,),)
            _check_abstract(dissipation.fn, (n, n), want, f"{where}: the dissipation")
    if potential is not None:
        _check_potential(N, potential, name)
