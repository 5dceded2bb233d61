"""The quadrotor model: nonlinear dynamics (SPEC section 1), hover linearization, ZOH discretization.

State x (12): [x, y, z, phi, theta, psi, xdot, ydot, zdot, p, q, r], z up (m, rad, m/s, rad/s).
Input u (4): rotor thrust deviations from hover F1..F4 (N). Output y = C x = [x, y, z, psi].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadstudy.vehicle.params import QuadParams

N_STATES, N_INPUTS, N_OUTPUTS = 12, 4, 4
OUTPUT_INDEX = np.array([0, 1, 2, 5])  # rows of C, eq. 2.18
ANGLE_INDEX = np.array([3, 4, 5])  # phi, theta, psi
VELOCITY_INDEX = np.array([6, 7, 8])


def rotation_zyx(phi: float, theta: float, psi: float) -> np.ndarray:
    """Body-to-world rotation R_ZYX (eq. 2.10), (3, 3)."""
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    return np.array(
        [
            [cp * ct, cp * sf * st - cf * sp, sf * sp + cf * cp * st],
            [ct * sp, cf * cp + sf * sp * st, cf * sp * st - cp * sf],
            [-st, ct * sf, cf * ct],
        ]
    )


def euler_rate_matrix(phi: float, theta: float) -> np.ndarray:
    """T_phithetapsi mapping body rates [p, q, r] to Euler-angle rates (eq. 2.9), (3, 3)."""
    cf, sf, ct, tt = np.cos(phi), np.sin(phi), np.cos(theta), np.tan(theta)
    return np.array([[1.0, sf * tt, cf * tt], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]])


def rotor_torques(u: np.ndarray, params: QuadParams) -> np.ndarray:
    """Body angular accelerations [pdot, qdot, rdot] (rad/s^2) from rotor forces u (4,) N (eqs. 2.4-2.6
    for rotors at (x_i, y_i) with yaw directions s_i): [sum y_i F_i / I_xx, -sum x_i F_i / I_yy,
    (K_m / K_f) sum s_i F_i / I_zz]. The paper's + configuration gives l (F2 - F4) / I, l (F1 - F3) / I."""
    ixx, iyy, izz = params.principal_inertia
    x, y, s = params.rotor_arrays
    return np.array([(y @ u) / ixx, -(x @ u) / iyy, params.yaw_torque_per_thrust * (s @ u) / izz])


def torque_matrix(params: QuadParams) -> np.ndarray:
    """(3, 4): d[pdot, qdot, rdot]/du, the rows of ``rotor_torques`` (the same at every state)."""
    ixx, iyy, izz = params.principal_inertia
    x, y, s = params.rotor_arrays
    return np.vstack([y / ixx, -x / iyy, params.yaw_torque_per_thrust * s / izz])


def gyroscopic_coefficients(params: QuadParams) -> tuple[float, float, float]:
    """((I_yy - I_zz) / I_xx, (I_zz - I_xx) / I_yy, (I_xx - I_yy) / I_zz): Euler's coupling per
    product of body rates (``gyroscopic``), all zero for an isotropic airframe."""
    ixx, iyy, izz = params.principal_inertia
    return (iyy - izz) / ixx, (izz - ixx) / iyy, (ixx - iyy) / izz


def gyroscopic(rates: np.ndarray, params: QuadParams) -> np.ndarray:
    """Euler's coupling [kx q r, ky p r, kz p q] (rad/s^2) of ``gyroscopic_coefficients``."""
    kx, ky, kz = gyroscopic_coefficients(params)
    p, q, r = rates
    return np.array([kx * q * r, ky * p * r, kz * p * q])


def dynamics(x: np.ndarray, u: np.ndarray, params: QuadParams, force: np.ndarray | None = None) -> np.ndarray:
    """Nonlinear continuous-time dynamics xdot = f(x, u, f_ext) (SPEC section 1), (12,).

    x: (12,) state. u: (4,) thrust deviations (N). force: (3,) world-frame external force (N).
    Written in plain array arithmetic so that it also evaluates on complex inputs (``jacobians``).
    """
    phi, theta, psi = x[3:6]
    thrust = np.sum(u) + 4.0 * params.hover_thrust_per_rotor
    acceleration = rotation_zyx(phi, theta, psi)[:, 2] * thrust / params.mass - [0.0, 0.0, params.gravity]
    if force is not None:
        acceleration = acceleration + np.asarray(force) / params.mass
    angular = rotor_torques(u, params) + gyroscopic(x[9:12], params)
    return np.concatenate([x[6:9], euler_rate_matrix(phi, theta) @ x[9:12], acceleration, angular])


def jacobians(params: QuadParams, step: float = 1e-20) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) = Jacobians of ``dynamics`` at hover (eqs. 2.14-2.15), by complex-step differentiation.

    Complex steps give derivatives exact to machine precision (no subtractive cancellation), so the
    result can be compared with SPEC's closed form bit for bit up to rounding.
    """

    def column(fun, n: int) -> np.ndarray:
        return np.column_stack([np.imag(fun(1j * step * np.eye(n)[i])) / step for i in range(n)])

    zero_x, zero_u = np.zeros(N_STATES), np.zeros(N_INPUTS)
    a = column(lambda dx: dynamics(zero_x + dx, zero_u, params), N_STATES)
    b = column(lambda du: dynamics(zero_x, zero_u + du, params), N_INPUTS)
    return a, b


def output_matrix() -> np.ndarray:
    """C (4, 12), eq. 2.18: y = [x, y, z, psi]."""
    c = np.zeros((N_OUTPUTS, N_STATES))
    c[np.arange(N_OUTPUTS), OUTPUT_INDEX] = 1.0
    return c


def force_input_matrix(params: QuadParams) -> np.ndarray:
    """E (12, 3): how a world-frame force (N) enters the linear model, [0; I_3/m] on the velocities."""
    e = np.zeros((N_STATES, 3))
    e[VELOCITY_INDEX, np.arange(3)] = 1.0 / params.mass
    return e


def zoh(a: np.ndarray, b: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization (MATLAB ``c2d`` default) via the augmented expm."""
    from scipy.linalg import (
        expm,  # here, not at the top: reading a log or a study needs no scipy.linalg
    )

    n, m = b.shape
    augmented = np.zeros((n + m, n + m))
    augmented[:n, :n], augmented[:n, n:] = a, b
    phi = expm(augmented * ts)
    return phi[:n, :n], phi[:n, n:]


@dataclass(frozen=True)
class LinearModel:
    """Hover linearization (continuous) and its ZOH discretization at ``ts`` (eqs. 2.16-2.20).

    a, b: continuous (12, 12), (12, 4). ad, bd: discrete. ed: (12, 3) discrete force input.
    c: (4, 12) output matrix.
    """

    params: QuadParams
    ts: float
    a: np.ndarray
    b: np.ndarray
    ad: np.ndarray
    bd: np.ndarray
    ed: np.ndarray
    c: np.ndarray

    @classmethod
    def at_hover(cls, params: QuadParams, ts: float) -> LinearModel:
        """The model of ``params`` at ``ts``, built once per process (``HOVER_MODELS``)."""
        key = (params, ts)
        model = HOVER_MODELS.get(key)  # read once: another thread (a threaded Dask worker) may clear it
        if model is None:
            if len(HOVER_MODELS) >= CACHE_SIZE:
                HOVER_MODELS.clear()
            model = HOVER_MODELS[key] = cls.linearised(params, ts)
        return model

    @classmethod
    def linearised(cls, params: QuadParams, ts: float) -> LinearModel:
        """The model computed (complex-step Jacobians, ZOH), its arrays read-only (it may be shared)."""
        a, b = jacobians(params)
        e = force_input_matrix(params)
        ad, bde = zoh(a, np.hstack([b, e]), ts)
        arrays = [a, b, ad, bde[:, :N_INPUTS], bde[:, N_INPUTS:], output_matrix()]
        for array in arrays:
            array.setflags(write=False)
        return cls(params, ts, *arrays)


#: The hover models of this process by (vehicle, sample time): a study's cases share a few vehicles
#: and sample times, and a model costs a complex-step Jacobian and a matrix exponential. Cleared
#: when it holds CACHE_SIZE models (a sweep over many vehicles then rebuilds, it does not grow).
HOVER_MODELS: dict[tuple[QuadParams, float], LinearModel] = {}
CACHE_SIZE = 64
