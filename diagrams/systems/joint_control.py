"""Joint-space controllers of chapter 6 (Theorems 6.3 to 6.7) as Drake ``LeafSystem``s.

Drake writes the dynamics as ``M(q) vdot + C(q, v) v = tau_g(q) + tau`` (``tau_g = -dV/dq``),
the book as ``M qddot = n + tau`` with ``n = -(C qdot + dV/dq)``: so ``n = tau_g - C v``.
Every controller evaluates M, C(q, v) v and tau_g from a plant (its own context), so it works
for any fully actuated plant whose velocities are the time derivatives of its positions.

``model_scale`` multiplies the model the controller uses (M, C v and tau_g): the book's
model-mismatch factor ``m_a / m`` of Example 6.9 when every mass is off by the same ratio.

Commanded torques are clipped to the plant's effort limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RealContinuousLyapunovEquation
from pydrake.systems.framework import LeafSystem

from ibvs.validation import FieldError, require_positive


def gain_matrix(name: str, value, n: int, diagonal: bool = False) -> np.ndarray:
    """An n x n gain from a scalar (times I), a list of n (diagonal) or an n x n matrix.

    Raises a ValueError naming ``name`` unless the gain is symmetric positive definite (and
    diagonal, when ``diagonal``).
    """
    G = np.asarray(value, dtype=float)
    if G.ndim == 0:
        G = require_positive(name, G) * np.eye(n)
    elif G.shape == (n,):
        G = np.diag(G)
    elif G.shape != (n, n):
        raise FieldError(f"{name}", f"must be a scalar, {n} values or a {n}x{n} matrix "
                         f"(got shape {G.shape})")
    if not np.all(np.isfinite(G)):
        raise FieldError(f"{name}", f"must be finite (got {G.tolist()})")
    if diagonal and np.any(G != np.diag(np.diag(G))):
        raise FieldError(f"{name}", f"must be diagonal (got {G.tolist()})")
    if not np.allclose(G, G.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(G).max())):
        raise FieldError(f"{name}", f"must be symmetric (got {G.tolist()})")
    smallest = np.linalg.eigvalsh(G).min()
    if smallest <= 0:
        raise FieldError(f"{name}", f"must be positive definite (smallest eigenvalue {smallest:g})")
    return G


@dataclass
class PdGains:
    """Outer-loop gains G0 (position) and G1 (rate) of Theorems 6.3 to 6.5.

    Each is a scalar (times I), a list of per-joint values, or a symmetric positive definite
    matrix.
    """

    g0: float | list = 1.0
    g1: float | list = 1.0


@dataclass
class SlidingModeSettings:
    """Theorem 6.5 (discontinuous) and 6.6 (``regularized``, boundary layer ``epsilon``).

    ``u = -k s/|s|`` with ``s = B^T P x``, ``x = (e, edot)``, P solving
    ``A^T P + P A = -Q`` for ``A = [[0, I], [-G0, -G1]]``; inside ``|s| <= epsilon`` the
    discontinuous law gives 0 and the regularized one ``-k s / epsilon``.
    """

    g0: float | list = 40.0
    g1: float | list = 4.0
    k: float = 7.0
    epsilon: float = 1e-12
    regularized: bool = False
    q: float | list = 1.0  # Q of the Lyapunov equation


@dataclass
class PassivityGains:
    """Theorem 6.7: Lambda (``lam``) and K (``k``), each positive diagonal."""

    lam: float | list = 1.0
    k: float | list = 10.0


def coriolis_product(plant, context, v, y) -> np.ndarray:
    """C(q, v) y for the Christoffel-form C, from two bias-term evaluations.

    ``C(q, v) v`` is a quadratic form in v whose symmetric bilinear form is ``C(q, v) y``
    (the Christoffel symbols are symmetric in their two velocity indices), so by polarization
    ``C(q, v) y = (b(v + y) - b(v - y)) / 4`` with ``b(w) = C(q, w) w``. The context's
    velocities are left at v.
    """
    v, y = np.asarray(v, dtype=float), np.asarray(y, dtype=float)
    plant.SetVelocities(context, v + y)
    b_plus = plant.CalcBiasTerm(context)
    plant.SetVelocities(context, v - y)
    b_minus = plant.CalcBiasTerm(context)
    plant.SetVelocities(context, v)
    return (b_plus - b_minus) / 4.0


class TorqueController(LeafSystem):
    """Common ports and model evaluation of the torque controllers (not used on its own).

    .. pydrake_system::

        name: TorqueController
        input_ports:
        - estimated_state
        - <desired_port_name>
        output_ports:
        - torque

    ``estimated_state`` is the plant state (q, v). The desired input stacks a value, its rate
    and its acceleration (each ``desired_size / 3`` long). ``torque`` is in actuator order,
    clipped to the plant's effort limits. Subclasses implement ``_generalized_force``.

    ``plant`` (finalized) may be the simulated plant or a separate model of it; the controller
    evaluates it in a context of its own. All its degrees of freedom must be actuated joints
    (models welded to the world, such as a target board, are fine).
    """

    def __init__(self, plant, desired_port_name: str, desired_size: int,
                 model_scale: float = 1.0):
        super().__init__()
        n = plant.num_velocities()
        if plant.num_positions() != n or plant.num_actuators() != n:
            raise FieldError("plant", "must be fully actuated with q_dot = v (got "
                             f"{plant.num_positions()} positions, {n} velocities, "
                             f"{plant.num_actuators()} actuators)")
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()
        self._model_scale = require_positive("model_scale", model_scale)
        self._n = n
        self._actuation_from_force = np.linalg.inv(plant.MakeActuationMatrix())
        self._effort_limit = plant.GetEffortUpperLimits()
        self._state_port = self.DeclareVectorInputPort("estimated_state", 2 * n)
        self._desired_port = self.DeclareVectorInputPort(desired_port_name, desired_size)
        self.DeclareVectorOutputPort(
            "torque", n, self._calc_torque,
            prerequisites_of_calc={self._state_port.ticket(), self._desired_port.ticket()})

    def get_estimated_state_input_port(self):
        return self._state_port

    def get_desired_input_port(self):
        return self._desired_port

    def get_torque_output_port(self):
        return self.GetOutputPort("torque")

    def _set_plant_state(self, context) -> tuple[np.ndarray, np.ndarray]:
        x = self._state_port.Eval(context)
        q, v = x[:self._n], x[self._n:]
        self._plant.SetPositions(self._plant_context, q)
        self._plant.SetVelocities(self._plant_context, v)
        return q, v

    def _mass_matrix(self) -> np.ndarray:
        return self._model_scale * self._plant.CalcMassMatrix(self._plant_context)

    def _bias(self) -> np.ndarray:
        """C(q, v) v of the controller's model."""
        return self._model_scale * self._plant.CalcBiasTerm(self._plant_context)

    def _gravity(self) -> np.ndarray:
        """tau_g = -dV/dq of the controller's model."""
        return self._model_scale * self._plant.CalcGravityGeneralizedForces(self._plant_context)

    def _coriolis_product(self, v, y) -> np.ndarray:
        """C(q, v) y of the controller's model."""
        return self._model_scale * coriolis_product(self._plant, self._plant_context, v, y)

    def _computed_torque(self, vdot) -> np.ndarray:
        """The generalized force ``M vdot + C v - tau_g`` (the book's ``M v - n``)."""
        return self._mass_matrix() @ vdot + self._bias() - self._gravity()

    def _calc_torque(self, context, output):
        q, v = self._set_plant_state(context)
        desired = np.asarray(self._desired_port.Eval(context)).reshape(3, -1)
        force = self._generalized_force(q, v, *desired)
        u = self._actuation_from_force @ force
        output.SetFromVector(np.clip(u, -self._effort_limit, self._effort_limit))

    def _generalized_force(self, q, v, value_d, rate_d, acceleration_d) -> np.ndarray:
        raise NotImplementedError


class JointController(TorqueController):
    """A joint-space controller: desired input ``desired_trajectory`` = (q_d, qdot_d, qddot_d).

    .. pydrake_system::

        name: JointController
        input_ports:
        - estimated_state
        - desired_trajectory
        output_ports:
        - torque
    """

    def __init__(self, plant, model_scale: float = 1.0):
        n = plant.num_velocities()
        super().__init__(plant, "desired_trajectory", 3 * n, model_scale)


class ComputedTorqueController(JointController):
    """Exact computed torque with a PD outer loop (Theorem 6.3).

    ``tau = M w - n`` with ``w = qddot_d - G1 edot - G0 e``, ``e = q - q_d``: with an exact
    model the error obeys ``e'' + G1 e' + G0 e = 0``.
    """

    def __init__(self, plant, gains: PdGains, model_scale: float = 1.0):
        super().__init__(plant, model_scale)
        self._G0 = gain_matrix("gains.g0", gains.g0, self._n)
        self._G1 = gain_matrix("gains.g1", gains.g1, self._n)

    def _generalized_force(self, q, v, q_d, v_d, a_d):
        return self._computed_torque(a_d - self._G1 @ (v - v_d) - self._G0 @ (q - q_d))


class PdGravityController(JointController):
    """PD with gravity compensation (Theorem 6.4): ``tau = -G1 edot - G0 e + dV/dq``.

    The theorem's setpoint law uses ``qdot``; ``edot = qdot - qdot_d`` is the same for a
    constant q_d. The desired acceleration is not used.
    """

    def __init__(self, plant, gains: PdGains, model_scale: float = 1.0):
        super().__init__(plant, model_scale)
        self._G0 = gain_matrix("gains.g0", gains.g0, self._n)
        self._G1 = gain_matrix("gains.g1", gains.g1, self._n)

    def _generalized_force(self, q, v, q_d, v_d, a_d):
        return -self._G1 @ (v - v_d) - self._G0 @ (q - q_d) - self._gravity()


def sliding_mode_lyapunov_matrix(G0: np.ndarray, G1: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """P solving ``A^T P + P A = -Q`` for the error dynamics ``A = [[0, I], [-G0, -G1]]``."""
    n = G0.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-G0, -G1]])
    return RealContinuousLyapunovEquation(A, Q)


class SlidingModeController(JointController):
    """Approximate dynamic inversion with a sliding-mode term (Theorems 6.5 and 6.6).

    ``tau = M_a (qddot_d - G1 edot - G0 e + u) - n_a`` with ``u`` of ``SlidingModeSettings``;
    ``M_a, n_a`` are the model scaled by ``model_scale``.
    """

    def __init__(self, plant, settings: SlidingModeSettings, model_scale: float = 1.0):
        super().__init__(plant, model_scale)
        n = self._n
        self._G0 = gain_matrix("gains.g0", settings.g0, n)
        self._G1 = gain_matrix("gains.g1", settings.g1, n)
        Q = gain_matrix("sliding_mode.q", settings.q, 2 * n)
        self._k = require_positive("sliding_mode.k", settings.k)
        self._epsilon = require_positive("sliding_mode.epsilon", settings.epsilon)
        self._regularized = bool(settings.regularized)
        self.P = sliding_mode_lyapunov_matrix(self._G0, self._G1, Q)

    def sliding_term(self, e, edot) -> np.ndarray:
        """The switching term u for the error (e, edot)."""
        s = self.P[self._n:, :] @ np.concatenate([e, edot])  # B^T P x
        norm = np.linalg.norm(s)
        if norm > self._epsilon:
            return -self._k * s / norm
        return -self._k * s / self._epsilon if self._regularized else np.zeros_like(s)

    def _generalized_force(self, q, v, q_d, v_d, a_d):
        e, edot = q - q_d, v - v_d
        w = a_d - self._G1 @ edot - self._G0 @ e + self.sliding_term(e, edot)
        return self._computed_torque(w)


class PassivityController(JointController):
    """The passivity-based controller (Theorem 6.7).

    ``tau = M a + C(q, qdot) v_r + dV/dq - K r`` with ``r = edot + Lambda e``,
    ``v_r = qdot_d - Lambda e`` and ``a = qddot_d - Lambda edot``; C is the Christoffel form
    (``coriolis_product``), for which ``Mdot - 2C`` is skew-symmetric.
    """

    def __init__(self, plant, gains: PassivityGains, model_scale: float = 1.0):
        super().__init__(plant, model_scale)
        self._Lambda = gain_matrix("gains.lam", gains.lam, self._n, diagonal=True)
        self._K = gain_matrix("gains.k", gains.k, self._n, diagonal=True)

    def _generalized_force(self, q, v, q_d, v_d, a_d):
        e, edot = q - q_d, v - v_d
        r = edot + self._Lambda @ e
        v_r = v_d - self._Lambda @ e
        a = a_d - self._Lambda @ edot
        return (self._mass_matrix() @ a + self._coriolis_product(v, v_r) - self._gravity()
                - self._K @ r)
