r"""PBDS on tangent-bundle tasks F_i: TM -> TN_i (Sec. IV-B, Appendix D).

What is computed
----------------
Each task i has an embedded task map f_i: M -> N_i in R^{d_i}, N_i parallelizable, and a
metric G_i(x, xdot) on R^{2 d_i} that may depend on the velocity. Index convention: natural
order z = (x, xdot), position block first; Appendix D's permuted coordinates are
(xdot, x), so its "lower-right quadrant" g^a is our G[:d, :d]. Christoffel symbols
Gamma[k, i, j] = Gamma^k_ij = 1/2 G^kh (d_i G_jh + d_j G_ih - d_h G_ij), by autodiff
(``metrics.christoffel``), in closed log form for conformal barrier metrics.

Along a robot curve the task curve in R^{2d} is z = (x, xdot) with zdot = (xdot, xddot),
xdot = J qd, xddot = J qdd + Jdot qd. The permutation puts the acceleration xddot in the
"velocity" slot, the vertical projection keeps V = (xdot, 0), and the task's local PBDS
(Definition D.1) asks, on the position rows,

    xddot + Gamma^x(zdot, V) = (G^-1)[:d, :d] (F_D - grad Phi).

With L[k, i] = Gamma^k_ij V^j (k < d), L = [L_x | L_v], Gamma^x(zdot, V) = L_x xdot +
L_v (J qdd + Jdot qd), which is linear in qdd:

    C qdd = A,   C = J + Xi^v,   Xi^v = L_v J,
                 A = (G^-1)[:d, :d] (F_D - grad Phi) - (Jdot + Xi^a) qd,
                 Xi^a qd = L_x xdot + L_v Jdot qd,

and the tasks combine by weighted least squares (eq. 51-53),
qdd = (sum C^T w^a C)^+ sum C^T w^a A, w^a evaluated at (x, xdot).

Relation to the printed paper (checked by the tests):

- Sec. IV-B's general formula prints A = ... - (Jdot - Xi^a) qd; the derivation above (and
  its own Id_R special case) gives + Xi^a, as for eq. 8 of the base policy.
- Its Id_R special case calls the two terms the other way round: there the term in the
  denominator (ours Xi^v = 1/2 g^-1 d_v g qd) is named Xi^a and the numerator term
  (ours Xi^a qd = 1/2 g^-1 d_x g qd^2) Xi^v. We keep the names of the general formula.
- For f = Id_R with uniform weights and G = blockdiag(g(x, v), h), both reduce to
  qdd = sum_i (1 + Xi^v_i) (g_i^-1 F_i - Xi^a_i qd) / sum_i (1 + Xi^v_i)^2 : a
  velocity-dependent metric changes the task's "force" and the total "mass".

Reduction to the base policy. If G(x, xdot) = blockdiag(g(x), h) with g independent of xdot,
then Gamma^x_{v x} = 0, so Xi^v = 0, C = J, and the position rows of the connection are the
Levi-Civita connection of g, so A = g^-1 (F_D - grad Phi) - (Jdot qd + Gamma_g(xdot, xdot)):
exactly eq. 7-8. The velocity block h never enters (``lift`` uses h = g, the diagonal lift).
On a curved N the ambient residual's g-normal part is annihilated by J^T w when w = g (or a
multiple): then the Gauss formula makes this equal to the base policy in charts of N.

Geometric consistency. N enters only through its embedding (no charts of N), and the least
squares ranges over the affine space of robot accelerations, so the embedded robot
acceleration does not depend on the chart of M (property tests on S^1 and SO(3)).

Why N must be parallelizable: Appx. D's permutation sigma_TN swaps position and velocity as
points of a trivialised TN = N x R^n; on S^2 no such global trivialisation exists, and a task
on it is refused with ``DomainError`` (``is_parallelizable``: R^n, S^1, S^3, S^7, SO(3) and
products with a parallelizable factor, e.g. S^2 x R). The arithmetic above only uses the
embedding R^{2d}; the restriction is the paper's, for the construction to be intrinsic.
"""

from pbds.tangent import base_form as _base_form
from pbds.tangent import limits, metrics, policy, task
from pbds.tangent.base_form import *  # noqa: F403 (binds base_form, the function)
from pbds.tangent.limits import *  # noqa: F403
from pbds.tangent.metrics import *  # noqa: F403
from pbds.tangent.policy import *  # noqa: F403
from pbds.tangent.task import *  # noqa: F403

__all__ = [*metrics.__all__, *task.__all__, *policy.__all__, *limits.__all__, *_base_form.__all__]
