"""The normal force loop of the hybrid controller as a sampled system: its poles, the largest
bandwidth the control period and the measurement delay allow, and the bandwidth scheduled
from the contact's stiffness (issue 14).

The loop (eq. 19-20, ``control/hybrid/tasks.py`` ``NormalForceTask``). Along the contact normal, with
the penetration delta (m, into the surface), the force f = k_e delta (N) and its rate
phi = k_e delta' (N/s), the step commands the normal acceleration a (m/s^2, into the
surface) from the readings taken `delay` periods earlier,

    k_e a_k = f_d'' + kv (f_d' - phi_{k-d}) + kp (f_d - f_{k-d}),      kp = w^2, kv = 2 zeta w,

and the arm holds it over the period T (zero-order hold of the torque). Between samples

    f_{k+1}   = f_k + T phi_k + T^2/2 (k_e a_k)
    phi_{k+1} = phi_k + T (k_e a_k).

k_e cancels: the sampled loop's poles depend on w T, zeta and the delay only
(``closed_loop_poles``), and so does the largest stable bandwidth (``max_bandwidth``).

What k_e does change is what a disturbance does. A force F_d (N) along the normal that the
model does not know (payload estimate, friction, the reading's lag behind a rising force)
accelerates the arm by F_d / m_eff, m_eff the arm's effective mass along the normal
(``planning.impact_speed.effective_mass``, 1 / (n^T J M^-1 J^T n)). In force units that is
k_e F_d / m_eff, so the force error settles at

    e = (k_e / m_eff) F_d / w^2 = (w_c / w)^2 F_d,      w_c = sqrt(k_e / m_eff),

w_c the contact's own natural frequency (the arm's mass on the surface's spring). A loop
slower than w_c multiplies every disturbance force by (w_c / w)^2: at k_e = 1e7 N/m and
m_eff = 84 kg (the deburring pose) w_c = 345 rad/s, and the paper's w = 40 rad/s turns a 1 N
model error into 74 N of force error. The schedule (``scheduled_bandwidth``) is therefore

    w = clamp(w_c, w_nominal, max_bandwidth(T, delay) / margin):

never slower than the contact itself (a disturbance force reaches the force error at most
one to one), never slower than the nominal design, and inside the sampled loop's stability
region by a gain `margin`. Above k_e = m_eff (w_max / margin)^2 the contact is faster than
a loop sampled at T can follow; the schedule then stays at its cap and the error grows as
(w_c / w_max)^2: such a contact needs a compliant tool or a faster loop, which
``stiffness_limit`` states.

A payload beyond the wrist sensor (mass m_p) adds a loop of its own. Pressing, the reading is
compensated for the payload's inertia at the low-passed acceleration only (the commanded one
would carry the F/T noise back in), so at the sampling rate it reads f + m_p a_{k-1}: the law
feeds back the acceleration it commanded with gain -kp m_p / k_e = -(w / w_p)^2, w_p =
sqrt(k_e / m_p) the payload's own frequency on the contact (``payload_frequency``). Past 1
that pole leaves the unit circle at z = -1, a 500 Hz chatter at 1 kHz: 12 kg on a 1e4 N/m
casting at w = 40 rad/s (w_p = 28.9 rad/s) never built up its force. The C step's schedule
keeps w within w_p / sqrt(payload_gain_margin) (``HybridGains``); the poles here, with the
arm taking its commanded acceleration exactly, put the limit at 0.98 w_p, and the simulated
arm, its QP and its filters, ran away only beyond about 1.25 w_p.
"""

from __future__ import annotations

import math

import numpy as np

GAIN_MARGIN = 2.0  # the scheduled bandwidth stays this factor below the largest stable one


def closed_loop_poles(bandwidth: float, period: float, delay: int = 0, damping_ratio: float = 1.0,
                      payload_frequency: float = math.inf) -> np.ndarray:  # fmt: skip
    """Poles (z plane) of the sampled normal force loop.

    Args:
        bandwidth: w, rad/s (kp = w^2 in 1/s^2, kv = 2 zeta w in 1/s).
        period: T, s.
        delay: the readings' delay, whole periods (0: the sample taken at the step).
        damping_ratio: zeta.
        payload_frequency: w_p = sqrt(k_e / m_p), rad/s, of a payload beyond the sensor whose
            inertia the reading carries (f + m_p a_{k-1}); inf: none.

    State x_k = (f_k, phi_k, f_{k-1}, phi_{k-1}, ..., f_{k-d}, phi_{k-d}) with f_d = 0 (the
    homogeneous loop), and with a payload u_{k-1} = k_e a_{k-1} of each sample too; the poles
    are the eigenvalues of its transition matrix.
    """
    if not (bandwidth > 0.0 and period > 0.0 and delay >= 0 and payload_frequency > 0.0):
        raise ValueError("bandwidth, period and payload_frequency must be > 0, delay >= 0")
    kp, kv, T = bandwidth**2, 2.0 * damping_ratio * bandwidth, period
    width = 2 if math.isinf(payload_frequency) else 3  # (f, phi) or (f, phi, u_{-1}) per sample
    n = width * (delay + 1)
    A = np.zeros((n, n))
    # u_k = k_e a_k = -kv phi_{k-d} - kp (f_{k-d} + u_{k-1-d} / w_p^2): the delayed sample
    u = np.zeros(n)
    u[width * delay] = -kp
    u[width * delay + 1] = -kv
    if width == 3:
        u[width * delay + 2] = -kp / payload_frequency**2
        A[2] = u
    A[0, 0], A[0, 1] = 1.0, T
    A[1, 1] = 1.0
    A[0] += 0.5 * T * T * u
    A[1] += T * u
    for i in range(1, delay + 1):  # shift register of the older samples
        A[width * i : width * (i + 1), width * (i - 1) : width * i] = np.eye(width)
    return np.linalg.eigvals(A)


def spectral_radius(bandwidth: float, period: float, delay: int = 0, damping_ratio: float = 1.0,
                    payload_frequency: float = math.inf) -> float:  # fmt: skip
    """Largest pole magnitude of the sampled loop (< 1: stable)."""
    return float(np.max(np.abs(closed_loop_poles(bandwidth, period, delay, damping_ratio, payload_frequency))))


def max_bandwidth(
    period: float, delay: int = 0, damping_ratio: float = 1.0, payload_frequency: float = math.inf
) -> float:
    """The largest w (rad/s) for which the sampled loop is stable (bisection on the spectral
    radius, which crosses 1 once as w grows from 0)."""
    low, high = 1e-6 / period, 1e-6 / period
    while spectral_radius(high, period, delay, damping_ratio, payload_frequency) < 1.0:
        low, high = high, 2.0 * high
    for _ in range(60):
        mid = 0.5 * (low + high)
        if spectral_radius(mid, period, delay, damping_ratio, payload_frequency) < 1.0:
            low = mid
        else:
            high = mid
    return low


def contact_frequency(stiffness: float, effective_mass: float) -> float:
    """w_c = sqrt(k_e / m_eff), rad/s: the arm's effective mass on the surface's spring."""
    if not (stiffness > 0.0 and effective_mass > 0.0):
        raise ValueError("stiffness and effective_mass must be > 0")
    return math.sqrt(stiffness / effective_mass)


def scheduled_bandwidth(stiffness: float, effective_mass: float, nominal: float, period: float, delay: int = 0,
                        damping_ratio: float = 1.0, margin: float = GAIN_MARGIN) -> float:  # fmt: skip
    """The force loop's bandwidth w (rad/s) for a contact: clamp(w_c, nominal, w_max / margin)."""
    cap = max_bandwidth(period, delay, damping_ratio) / margin
    return float(min(max(contact_frequency(stiffness, effective_mass), nominal), max(cap, nominal)))


def stiffness_limit(effective_mass: float, period: float, delay: int = 0, damping_ratio: float = 1.0,
                    margin: float = GAIN_MARGIN) -> float:  # fmt: skip
    """The stiffest contact (N/m) whose natural frequency the capped schedule still matches:
    m_eff (w_max / margin)^2. Stiffer contacts amplify disturbance forces by
    k_e / (m_eff w_cap^2)."""
    return effective_mass * (max_bandwidth(period, delay, damping_ratio) / margin) ** 2


__all__ = [
    "GAIN_MARGIN",
    "closed_loop_poles",
    "contact_frequency",
    "max_bandwidth",
    "scheduled_bandwidth",
    "spectral_radius",
    "stiffness_limit",
]
