"""The NLP of the jerk-limited re-timing: a CasADi/Ipopt problem over a RestToRestProfile.

Unknowns: b_k = sdot^2 and a_k = sddot at the inner grid points (``jerk_profile``). Limits,
each row as a fraction of its limit:

- speed-type limits (joint velocity |q'| sdot, tool speeds |dp/ds| sdot, |omega_s| sdot) are
  upper bounds on b: variable bounds at the grid points, and linear rows every quarter of an
  interval that also bound how far the parabola b(s) can bulge between them (``_b_inside``;
  without that allowance the optimizer put the bulge between the points: +0.5 % tool speed);
- joint acceleration q' a + q'' b (linear) and torque A a + B b + C + friction(q' sdot), for
  each payload at the ends of the piece, at the inner grid points;
- joint jerk sdot (q''' b + 3 q'' a) + q' sdddot at both ends of every interval (it jumps at
  grid points, where the path jerk sdddot = a'(s) sdot changes).

The path's third derivative is not smooth: a joint path from IK is a cubic spline whose q'''
is constant between its knots and jumps at each of them, several times per NLP interval. So
the jerk rows use the smallest and largest q''' anywhere in their interval (two one-sided
rows), not the value at the grid point: since b >= 0 the jerk is linear and monotone in q''',
so the two rows bound it for every q''' the interval holds. Imposing the values at a few
points instead misses the knots in between, whose overshoot then does not shrink when those
points are tightened (the cause of "limits still exceeded after 8 solves" on IK paths).

Rows that cannot come near their limit are left out (``RowTable.a_priori_usage``): Ipopt's
cost grows faster than linearly with the rows, and most of them (acceleration rows on a
torque-limited arm, jerk rows of joints that barely move) never matter. The bound is rigorous
at the grid points given the rows that stay; between them the dense check of the result
decides, and a row it finds violated is put back (``JerkNLP`` is then built again).

No expression can be undefined at an iterate: square roots and powers only take variables that
have positive lower bounds (b >= B_MIN, a_1 > 0 > a_N-1), and Ipopt keeps the bounds exactly
(bound_relax_factor = 0). The duration (objective) uses the constant-acceleration time
2 h / (sdot_k + sdot_k+1) on the inner intervals and the exact time on the end intervals; the
played-back duration is computed exactly by ``RestToRestProfile.knot_times``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from forgepath.planning.timing.constraints import (
    ACCELERATION,
    JERK,
    TOOL_ANGULAR_SPEED,
    TOOL_LINEAR_SPEED,
    TORQUE,
    VELOCITY,
)

FAMILIES = (VELOCITY, ACCELERATION, TORQUE, JERK, TOOL_LINEAR_SPEED, TOOL_ANGULAR_SPEED)
SPEED_STEP = 0.25  # b is bounded by the speed caps at points this fraction of an interval apart
SPEED_FRACTIONS = tuple(np.arange(0.0, 1.0 + 1e-9, SPEED_STEP))
B_MIN = 1e-10  # (path units / s)^2: keeps sdot away from 0 inside the path
A_MIN = 1e-9  # path units / s^2: the motion starts (a_1 >= A_MIN) and stops (a_N-1 <= -A_MIN)
SCREEN_BELOW = 0.9  # rows whose a-priori usage stays below this fraction of the limit are left out

# Row kinds: continuous quantities at inner grid points; jerk at the left / right end of an
# interval, bounded from above with q''' high and from below with q''' low.
POINT, JERK_LEFT_HIGH, JERK_LEFT_LOW, JERK_RIGHT_HIGH, JERK_RIGHT_LOW = range(5)


@dataclass(frozen=True)
class JerkPathData:
    """What the NLP needs of the path, on its grid s_0 .. s_N.

    Attributes:
        grid: (N + 1,) even grid.
        dq, ddq: (N + 1, n) q' and q'' at the grid points.
        dddq_low, dddq_high: (N, n) smallest and largest q''' inside each interval.
        torque: per load (a payload, a contact force held), (A, B, C), each (N + 1, n): the
            torque without friction is A sddot + B sdot^2 + C.
        speed_caps: family -> (N + 1,) largest b each speed-type limit allows (inf: none).
        speed_caps_inside: the same (N, len(SPEED_FRACTIONS)) at those fractions of each
            interval.
    """

    grid: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    dddq_low: np.ndarray
    dddq_high: np.ndarray
    torque: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]
    speed_caps: dict[str, np.ndarray]
    speed_caps_inside: dict[str, np.ndarray]

    @property
    def intervals(self) -> int:
        return len(self.grid) - 1

    @property
    def h(self) -> float:
        return float(self.grid[1] - self.grid[0])

    @property
    def b_max(self) -> np.ndarray:
        """(N + 1,) the largest b any speed-type limit allows at each grid point."""
        return np.min(np.column_stack(list(self.speed_caps.values())), axis=1)


@dataclass(frozen=True)
class JointLimitsForNLP:
    """Joint-side limits, (n,) each; acceleration entries may be inf (no row)."""

    acceleration_max: np.ndarray
    torque_max: np.ndarray
    jerk_max: np.ndarray
    friction_viscous: np.ndarray
    friction_coulomb: np.ndarray
    friction_smoothing: float


@dataclass(frozen=True)
class RowTable:
    """Every candidate limit row, one entry each (arrays of equal length).

    Attributes:
        family: index into FAMILIES.
        joint: joint index.
        payload: index into JerkPathData.torque (torque rows; 0 otherwise).
        kind: POINT or one of the JERK_* kinds.
        place: grid point (POINT) or interval (jerk rows).
        first, second: the grid intervals the row belongs to; its bound is the smaller of
            their tightened limits (a grid point is the right end of one interval and the left
            end of the next).
        a_priori_usage: an upper bound of |row| over every (b, a) the other rows allow at that
            place (b up to the speed caps, |a| and the path jerk up to what the rows of the
            most restrictive joint allow).
    """

    family: np.ndarray
    joint: np.ndarray
    payload: np.ndarray
    kind: np.ndarray
    place: np.ndarray
    first: np.ndarray
    second: np.ndarray
    a_priori_usage: np.ndarray

    def __len__(self) -> int:
        return len(self.family)

    def touching(self, intervals: np.ndarray, family: int, joint: np.ndarray) -> np.ndarray:
        """Mask of the rows of `family` and each (interval, joint) pair's joint that belong to
        that interval or its neighbours."""
        mask = np.zeros(len(self), dtype=bool)
        for i, j in zip(intervals, joint):
            near = (np.abs(self.first - i) <= 1) | (np.abs(self.second - i) <= 1)
            mask |= near & (self.family == family) & (self.joint == j)
        return mask


def row_table(data: JerkPathData, limits: JointLimitsForNLP) -> RowTable:
    """All candidate rows with their a-priori usage (see RowTable)."""
    n_int, nq = data.intervals, data.dq.shape[1]
    b_max = data.b_max
    sd = np.sqrt(b_max)
    dq, ddq = np.abs(data.dq), np.abs(data.ddq)
    # |a| at each grid point: no more than the acceleration or torque rows of any joint allow.
    with np.errstate(divide="ignore", invalid="ignore"):
        a_bar = np.min(np.where(dq > 0, (limits.acceleration_max + ddq * b_max[:, None]) / dq, np.inf), axis=1)
        friction = limits.friction_coulomb + limits.friction_viscous * dq * sd[:, None]
        for A, B, C in data.torque:
            room = limits.torque_max + np.abs(B) * b_max[:, None] + np.abs(C) + friction
            a_bar = np.minimum(a_bar, np.min(np.where(A != 0, room / np.abs(A), np.inf), axis=1))
    inner = np.arange(1, n_int)
    blocks = []

    def add(family, joint, payload, kind, place, first, second, usage):
        m = len(place)
        blocks.append((np.full(m, FAMILIES.index(family)), np.full(m, joint), np.full(m, payload), np.full(m, kind),
                       place, first, second, usage))  # fmt: skip

    for j in range(nq):
        if np.isfinite(limits.acceleration_max[j]):
            usage = (dq[:, j] * a_bar + ddq[:, j] * b_max) / limits.acceleration_max[j]
            add(ACCELERATION, j, 0, POINT, inner, inner - 1, inner, usage[inner])
        for p, (A, B, C) in enumerate(data.torque):
            gravity_and_speed = np.maximum(np.abs(C[:, j]), np.abs(B[:, j] * b_max + C[:, j]))
            usage = (np.abs(A[:, j]) * a_bar + gravity_and_speed + friction[:, j]) / limits.torque_max[j]
            add(TORQUE, j, p, POINT, inner, inner - 1, inner, usage[inner])
    intervals = np.arange(n_int)
    dddq = np.maximum(np.abs(data.dddq_low), np.abs(data.dddq_high))
    ends = ((intervals, (JERK_LEFT_HIGH, JERK_LEFT_LOW)), (intervals + 1, (JERK_RIGHT_HIGH, JERK_RIGHT_LOW)))
    for points, kinds in ends:
        other = sd[points, None] * (dddq * b_max[points, None] + 3 * ddq[points] * a_bar[points, None])
        with np.errstate(divide="ignore", invalid="ignore"):
            path_jerk = np.min(np.where(dq[points] > 0, (limits.jerk_max + other) / dq[points], np.inf), axis=1)
            usage = np.nan_to_num((other + dq[points] * path_jerk[:, None]) / limits.jerk_max, nan=np.inf)
        for j in range(nq):
            for kind in kinds:
                add(JERK, j, 0, kind, intervals, intervals, intervals, usage[:, j])
    columns = [np.concatenate([block[c] for block in blocks]) for c in range(8)]
    return RowTable(*columns)


@dataclass(frozen=True)
class _Built:
    """The included rows' expressions, in the order of `rows` (indices into the RowTable)."""

    expression: ca.MX
    rows: np.ndarray


class JerkNLP:
    """The Ipopt problem on one path with a chosen subset of the candidate rows.

    Built once per subset, solved with different tightenings.
    """

    def __init__(self, data: JerkPathData, limits: JointLimitsForNLP, table: RowTable, include: np.ndarray,
                 ipopt_max_iter: int = 3000, ipopt_print_level: int = 0):  # fmt: skip
        self.data = data
        self.table = table
        self.include = np.array(include, dtype=bool)
        n_int, h = data.intervals, data.h
        self.n_inner = n_int - 1
        # MX: each row block is one vector operation in the graph, so CasADi derives the
        # Jacobian and Hessian in 0.04 s instead of 0.4 s on an SX graph of every row's scalar
        # operations (the solve takes as long either way: Ipopt's linear algebra dominates).
        b = ca.MX.sym("b", n_int - 1)
        a = ca.MX.sym("a", n_int - 1)
        bb, aa = ca.vertcat(0, b, 0), ca.vertcat(0, a, 0)
        k = np.arange(1, n_int - 1)
        consistency = ca.vertcat(
            b[0] - 1.5 * h * a[0],
            b[-1] + 1.5 * h * a[-1],
            bb[k + 1] - bb[k] - h * (aa[k] + aa[k + 1]),
        )
        root = ca.sqrt(b)
        duration = ca.sqrt(6 * h / a[0]) + ca.sqrt(6 * h / -a[-1]) + ca.sum1(2 * h / (root[:-1] + root[1:]))
        built = _limit_rows(data, limits, table, self.include, b, a)
        b_inside = ca.vertcat(*[_b_inside(b, bb, aa, h, fraction) for fraction in SPEED_FRACTIONS])
        g = ca.vertcat(consistency, built.expression, b_inside)
        self._n_eq = consistency.shape[0]
        self._rows = built.rows
        self.rows = g.shape[0]
        options = {
            "ipopt.print_level": ipopt_print_level,
            "print_time": ipopt_print_level > 0,
            "ipopt.sb": "yes",
            "ipopt.max_iter": ipopt_max_iter,
            # Iterates keep the variable bounds exactly, so sqrt(b) and a_1^1.5 stay defined.
            "ipopt.bound_relax_factor": 0.0,
        }
        self._solver = ca.nlpsol("jerk_retiming", "ipopt", {"x": ca.vertcat(b, a), "f": duration, "g": g}, options)
        self.stats: dict = {}

    def bounds(self, scale: np.ndarray) -> tuple[np.ndarray, ...]:
        """lbx, ubx, lbg, ubg for the tightening `scale` (N, len(FAMILIES)): the fraction of
        each family's limit that interval i may use."""
        n_inner, table, rows = self.n_inner, self.table, self._rows
        family = table.family[rows]
        row_scale = np.minimum(scale[table.first[rows], family], scale[table.second[rows], family])
        kind = table.kind[rows]
        upper = np.where(np.isin(kind, (JERK_LEFT_LOW, JERK_RIGHT_LOW)), np.inf, row_scale)
        lower = np.where(np.isin(kind, (JERK_LEFT_HIGH, JERK_RIGHT_HIGH)), -np.inf, -row_scale)
        # Speed-type limits: b <= cap * scale^2 (the quantity is proportional to sdot = sqrt(b)),
        # at grid point k = 1 .. N-1 (intervals k-1 and k) and inside each interval.
        b_max = np.full(n_inner, np.inf)
        b_inside_max = np.full((self.data.intervals, len(SPEED_FRACTIONS)), np.inf)
        for name, cap in self.data.speed_caps.items():
            f = FAMILIES.index(name)
            b_max = np.minimum(b_max, cap[1:-1] * np.minimum(scale[:-1, f], scale[1:, f]) ** 2)
            b_inside_max = np.minimum(b_inside_max, self.data.speed_caps_inside[name] * scale[:, f, None] ** 2)
        b_inside_max = b_inside_max.T.ravel()  # rows by fraction, then by interval
        b_inside_min = np.full((len(SPEED_FRACTIONS), self.data.intervals), B_MIN)
        b_inside_min[0, 0] = b_inside_min[-1, -1] = -np.inf  # the rest at either end: b = 0 there
        lbg = np.concatenate([np.zeros(self._n_eq), lower, b_inside_min.ravel()])
        ubg = np.concatenate([np.zeros(self._n_eq), upper, b_inside_max])
        lbx = np.concatenate([np.full(n_inner, B_MIN), np.full(n_inner, -np.inf)])
        ubx = np.concatenate([b_max, np.full(n_inner, np.inf)])
        lbx[n_inner] = A_MIN  # a_1 > 0: the motion starts
        ubx[-1] = -A_MIN  # a_N-1 < 0: and stops
        return lbx, ubx, lbg, ubg

    def solve(self, x0: np.ndarray, scale: np.ndarray) -> tuple[np.ndarray, bool, str]:
        """Solve from x0 with the tightening `scale`; returns x, success and Ipopt's status."""
        lbx, ubx, lbg, ubg = self.bounds(scale)
        x0 = np.clip(x0, lbx, ubx)
        solution = self._solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        self.stats = self._solver.stats()
        return np.asarray(solution["x"]).ravel(), bool(self.stats["success"]), str(self.stats["return_status"])

    def profile_arrays(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """b and a at all grid points (zeros at the ends) from the unknowns x."""
        n = self.n_inner
        return np.concatenate([[0.0], x[:n], [0.0]]), np.concatenate([[0.0], x[n:], [0.0]])


def _b_inside(b: ca.MX, bb: ca.MX, aa: ca.MX, h: float, fraction: float) -> ca.MX:
    """An upper bound of b near `fraction` of every interval (N x 1), linear in the unknowns.

    Inside, b(sigma) = b_k + 2 a_k sigma + r sigma^2 with r = (a_k+1 - a_k) / h is a parabola:
    between two points delta apart it rises above the chord by at most |r| delta^2 / 4 where
    it is concave (r < 0). So b(sigma_i) - r delta^2 / 4 at points delta = h / 4 apart bounds b
    on the whole interval from above where the optimizer would bulge it between the points
    (and from below, for b >= B_MIN, where r > 0). The end intervals' b = b_1 (s / h)^(4/3)
    (constant path jerk from rest, mirrored on the last) is monotone."""
    n = bb.shape[0] - 1
    k = np.arange(1, n - 1)
    sigma = fraction * h
    slope = (aa[k + 1] - aa[k]) / h
    delta = h * SPEED_STEP
    return ca.vertcat(
        b[0] * fraction ** (4.0 / 3.0),
        bb[k] + 2 * aa[k] * sigma + slope * sigma**2 - slope * delta**2 / 4,
        b[-1] * (1.0 - fraction) ** (4.0 / 3.0),
    )


def _limit_rows(data: JerkPathData, limits: JointLimitsForNLP, table: RowTable, include: np.ndarray,
                b: ca.MX, a: ca.MX) -> _Built:  # fmt: skip
    """Expressions of the included rows, built per (family, joint, kind) block."""
    n_int, h = data.intervals, data.h
    bb, aa = ca.vertcat(0, b, 0), ca.vertcat(0, a, 0)
    sd = ca.vertcat(0, ca.sqrt(b), 0)
    slope = (aa[1:] - aa[:-1]) / h  # a'(s) on each interval: sdddot = slope * sdot inside
    path_jerk_first = a[0] ** 1.5 / np.sqrt(6 * h)  # constant on the end intervals
    path_jerk_last = (-a[-1]) ** 1.5 / np.sqrt(6 * h)
    expressions, order = [], []
    keys = np.column_stack([table.family, table.joint, table.payload, table.kind])
    for key in np.unique(keys[include], axis=0):
        family, j, payload, kind = (int(v) for v in key)
        rows = np.flatnonzero(include & np.all(keys == key, axis=1))
        place = table.place[rows]
        if kind == POINT:
            dq, ddq = ca.DM(data.dq[place, j]), ca.DM(data.ddq[place, j])
            b_p, a_p = bb[place], aa[place]
            if FAMILIES[family] == ACCELERATION:
                expression = (dq * a_p + ddq * b_p) / limits.acceleration_max[j]
            else:
                qd = dq * sd[place]
                friction = limits.friction_viscous[j] * qd
                if limits.friction_coulomb[j] != 0:
                    friction += limits.friction_coulomb[j] * ca.tanh(qd / limits.friction_smoothing)
                ta, tb, tc = (ca.DM(x[place, j]) for x in data.torque[payload])
                expression = (ta * a_p + tb * b_p + tc + friction) / limits.torque_max[j]
        else:
            point = place if kind in (JERK_LEFT_HIGH, JERK_LEFT_LOW) else place + 1
            dq, ddq = ca.DM(data.dq[point, j]), ca.DM(data.ddq[point, j])
            dddq = data.dddq_high if kind in (JERK_LEFT_HIGH, JERK_RIGHT_HIGH) else data.dddq_low
            sd_p = sd[point]
            path_jerk = slope[place] * sd_p
            for index, interval in enumerate(place):
                if interval == 0:
                    path_jerk[index] = path_jerk_first
                elif interval == n_int - 1:
                    path_jerk[index] = path_jerk_last
            expression = sd_p * (ca.DM(dddq[place, j]) * bb[point] + 3 * ddq * aa[point]) + dq * path_jerk
            expression = expression / limits.jerk_max[j]
        expressions.append(expression)
        order.append(rows)
    if not expressions:
        return _Built(ca.MX(0, 1), np.zeros(0, dtype=int))
    return _Built(ca.vertcat(*expressions), np.concatenate(order))
