"""Cascaded multirotor controller: trajectory reference -> per-motor throttle.

The control law only; it never touches JSBSim (`simulate` feeds it states and applies
its outputs), and it is not told the wind. The cascade, outer to inner, each stage a
few lines below:

0. disturbance observer: the velocity change over the last step, less what the thrust
   (the last commands through a first-order motor lag, along the measured thrust axis)
   and gravity explain, less the drag the model expects at the estimated air velocity,
   low-passed -> a residual acceleration; the horizontal residual moves the wind
   estimate (a Gauss-Newton step on the drag law) until the drag explains it;
1. position P + velocity P (PI vertically), with feed-forward of the planned velocity
   and acceleration, of the drag at the planned velocity through the estimated air,
   and minus the residual -> desired acceleration (horizontally the observer is the
   integral action);
2. desired acceleration + gravity -> thrust vector, limited to the airframe's tilt (for
   the vehicle: beyond it, the command aims inside it) and to a share of its thrust
   (altitude has priority over the horizontal) -> desired attitude (thrust direction
   plus a held heading) and collective thrust;
3. attitude P on the rotation error (geometric, as Lee et al. 2010) -> body rates;
4. body-rate PI with angular-acceleration damping -> angular acceleration -> torque
   (inertia);
5. X-quad mixer with desaturation (roll/pitch first, then collective, yaw last) ->
   per-rotor thrust -> throttle through the motor/propeller static curve.

Frames: the reference and the state are ENU (east, north, up, metres and m/s); the
attitude is JSBSim's (roll, pitch, yaw of the body x-forward, y-right, z-down axes
against north-east-down), body rates in the same body axes.

All arithmetic is on Python floats: at 200 Hz, small numpy arrays cost more than they
save. Between calls the controller keeps its integrators, the observer's state (the
previous velocity and body rates, the thrust estimate, the residual and the wind) and
the held heading; `reset()` returns it to rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from planner.flight.model import RHO_SL_KG_M3, Airframe, throttle_coefficients

__all__ = ["CascadeController", "Gains", "Mixer", "thrust_vector_limits"]

G = 9.80665


@dataclass(frozen=True)
class Gains:
    """Controller gains (SI, per second) and limits. Defaults suit `quad_x`.

    pos_*: position error (m) -> velocity correction (m/s); vel_*: velocity error
    (m/s) -> acceleration (m/s^2), integral terms in 1/s^2 with a clamp in m/s^2;
    att_*: rotation error (rad) -> body rate (rad/s); rate_*: rate error (rad/s) ->
    angular acceleration (rad/s^2), `rate_d` (s/s) damps it with the measured angular
    acceleration. `thrust_share` is the share of the full thrust the position loops may
    ask for, the rest is kept for attitude control. `min_rotor_share` keeps every rotor
    above that share of its full thrust while flying.

    The disturbance observer (`disturbance_observer`) learns, from the measured
    velocity change less what thrust (lagged by `motor_tau_s`) and gravity explain,
    the wind (horizontal air velocity, settling in `wind_tau_s`, at most `max_wind_m_s`)
    and a residual acceleration (low-pass `disturbance_tau_s`); see `CascadeController`.
    It is the horizontal integral action, hence `vel_xy_i` 0. `wind_slope_floor_m_s`
    regularises the wind update where the air speed, and so the drag's slope, is near 0.
    Tilted beyond the airframe's limit (by a gust's moment), the command aims
    `tilt_recovery` times the excess inside it. Near the ground (`near_ground`) the tilt
    is held to `ground_tilt_deg` plus what holding against the learnt disturbance needs,
    and the vehicle does not descend further while it moves over the ground faster than
    `touchdown_speed_m_s`.
    """

    pos_xy_p: float = 1.5
    pos_z_p: float = 1.5
    vel_xy_p: float = 3.0
    vel_xy_i: float = 0.0
    vel_z_p: float = 4.0
    vel_z_i: float = 2.0
    vel_i_limit_m_s2: float = 3.0
    att_p: float = 6.0
    yaw_p: float = 2.0
    rate_p: float = 40.0
    rate_i: float = 6.0
    rate_d: float = 1.0
    yaw_rate_p: float = 6.0
    yaw_rate_i: float = 1.0
    rate_i_limit_rad_s2: float = 20.0
    max_rate_rad_s: float = 4.0
    max_yaw_rate_rad_s: float = 1.0
    max_speed_correction_m_s: float = 5.0
    thrust_share: float = 0.92
    min_rotor_share: float = 0.04
    drag_feedforward: bool = True
    disturbance_observer: bool = True
    motor_tau_s: float = 0.08
    disturbance_tau_s: float = 0.15
    wind_tau_s: float = 2.0
    wind_slope_floor_m_s: float = 1.0
    max_wind_m_s: float = 30.0
    ground_tilt_deg: float = 5.0
    touchdown_speed_m_s: float = 1.0
    tilt_recovery: float = 3.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type in ("float", float) and (not math.isfinite(value) or value < 0.0):
                raise ValueError(f"{f.name} must be a finite number >= 0, got {value!r}")
        if not 0.0 < self.thrust_share <= 1.0:
            raise ValueError(f"thrust_share must be in (0, 1], got {self.thrust_share!r}")
        if not 0.0 <= self.min_rotor_share < 0.5:
            raise ValueError(f"min_rotor_share must be in [0, 0.5), got {self.min_rotor_share!r}")
        for name in ("wind_tau_s", "wind_slope_floor_m_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not self.ground_tilt_deg < 90.0:
            raise ValueError(f"ground_tilt_deg must be in [0, 90), got {self.ground_tilt_deg!r}")


@dataclass(frozen=True)
class Mixer:
    """X-quad allocation: (collective N, roll/pitch/yaw torque N m) -> rotor thrusts N.

    `inverse[i]` is row i of the inverse of the allocation matrix whose rows are
    sum(T), sum(-y T), sum(x T), sum(spin k T) over the rotors (body axes, metres).
    """

    inverse: tuple[tuple[float, float, float, float], ...]
    min_thrust_n: float
    max_thrust_n: float

    @classmethod
    def for_airframe(cls, airframe: Airframe, min_share: float) -> Mixer:
        """The mixer of `airframe` (its rotor layout and static full thrust)."""
        import numpy as np

        k = airframe.yaw_torque_per_thrust_m
        a = np.array(
            [
                [1.0] * len(airframe.rotors),
                [-r.y_m for r in airframe.rotors],
                [r.x_m for r in airframe.rotors],
                [r.spin * k for r in airframe.rotors],
            ]
        )
        inv = np.linalg.inv(a)
        t_max = airframe.rotor_thrust_n(1.0)
        return cls(
            inverse=tuple(tuple(float(v) for v in row) for row in inv),  # type: ignore[misc]
            min_thrust_n=min_share * t_max,
            max_thrust_n=t_max,
        )

    def allocate(
        self, collective_n: float, tx: float, ty: float, tz: float, out: list[float]
    ) -> bool:
        """Write rotor thrusts (N) into `out`; True when a limit forced a change.

        Roll and pitch keep priority: their spread is scaled down only when it does not
        fit between the rotor limits; then the collective is shifted into range; yaw
        gets what headroom is left.
        """
        lo, hi = self.min_thrust_n, self.max_thrust_n
        inv = self.inverse
        sat = False
        rp = [row[1] * tx + row[2] * ty for row in inv]
        spread = max(rp) - min(rp)
        if spread > hi - lo:
            scale = (hi - lo) / spread
            rp = [v * scale for v in rp]
            sat = True
        base = [row[0] * collective_n + v for row, v in zip(inv, rp, strict=True)]
        top, bottom = max(base), min(base)
        shift = 0.0
        if top > hi:
            shift = hi - top
        elif bottom < lo:
            shift = lo - bottom
        if shift:
            base = [v + shift for v in base]
            sat = True
        k = 1.0
        for row, b in zip(inv, base, strict=True):
            y = row[3] * tz
            if y > 0.0 and b + y > hi:
                k = min(k, (hi - b) / y)
            elif y < 0.0 and b + y < lo:
                k = min(k, (lo - b) / y)
        if k < 1.0:
            sat = True
            k = max(k, 0.0)
        for i, (row, b) in enumerate(zip(inv, base, strict=True)):
            out[i] = b + k * row[3] * tz
        return sat


def thrust_vector_limits(
    fx: float, fy: float, fz: float, *, tan_tilt: float, max_thrust_n: float, min_up_n: float
) -> tuple[float, float, float, bool, bool]:
    """Limit a desired thrust vector (ENU, N): vertical first, then the horizontal part
    to the tilt limit and to what the thrust left over allows.

    Returns (fx, fy, fz, horizontal_limited, vertical_limited).
    """
    v_lim = False
    if fz < min_up_n:
        fz, v_lim = min_up_n, True
    elif fz > max_thrust_n:
        fz, v_lim = max_thrust_n, True
    fh = math.hypot(fx, fy)
    fh_max = min(fz * tan_tilt, math.sqrt(max(max_thrust_n * max_thrust_n - fz * fz, 0.0)))
    if fh > fh_max:
        s = fh_max / fh
        return fx * s, fy * s, fz, True, v_lim
    return fx, fy, fz, False, v_lim


class CascadeController:
    """The cascade above for one airframe at a fixed step `dt_s` (s).

    Call `update(...)` once a step; read `throttle` (four values, 0..1, JSBSim engine
    order), `saturated` (a rotor limit changed the allocation this step) and, for
    airframes with their own rate loops, `rate_cmd_rad_s` and `collective_n`. The
    observer's estimates are `wind_m_s` (east, north; m/s, the velocity of the air) and
    `residual_m_s2` (ENU, m/s^2: what the drag model at that wind does not explain).
    """

    def __init__(
        self,
        airframe: Airframe,
        gains: Gains | None = None,
        *,
        dt_s: float,
        rho_kg_m3: float = RHO_SL_KG_M3,
    ) -> None:
        if not dt_s > 0.0:
            raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
        self.gains = gains if gains is not None else Gains()
        self.dt_s = dt_s
        self.mass_kg = airframe.mass_kg
        self.inertia = airframe.inertia_kg_m2
        self.tan_tilt = math.tan(math.radians(airframe.max_tilt_deg))
        self.tan_ground = math.tan(math.radians(self.gains.ground_tilt_deg))
        self.tilt_rad = math.radians(airframe.max_tilt_deg)
        self.cos_tilt = math.cos(self.tilt_rad)
        self.motor_k = dt_s / (self.gains.motor_tau_s + dt_s)
        self.mixer = Mixer.for_airframe(airframe, self.gains.min_rotor_share)
        self.max_total_n = self.gains.thrust_share * len(airframe.rotors) * self.mixer.max_thrust_n
        # drag per unit air speed squared over mass, 1/m: D(u) = -(kd |u| + kl) u (m/s^2)
        self.kd = (
            0.5 * rho_kg_m3 * airframe.drag_area_m2 / airframe.mass_kg
            if self.gains.drag_feedforward
            else 0.0
        )
        # and the rotors' momentum drag, linear in u: CDm sum_k sqrt(T_k) / m, 1/s, with
        # the thrust shared by the rotors (sum_k sqrt(T_k) = sqrt(n T)), T the collective
        self._kl_per_root_n = (
            airframe.momentum_drag_coef * math.sqrt(len(airframe.rotors)) / airframe.mass_kg
            if self.gains.drag_feedforward
            else 0.0
        )
        self.kl = self._kl_per_root_n * math.sqrt(airframe.weight_n)
        # observer gains per step: residual low-pass; wind step per unit of drag slope
        self.residual_k = dt_s / (self.gains.disturbance_tau_s + dt_s)
        self.wind_k = dt_s / self.gains.wind_tau_s if self.kd or self.kl else 0.0
        self.thr_a, self.thr_b, self.thr_c = throttle_coefficients(airframe, rho_kg_m3=rho_kg_m3)
        self.throttle = [0.0, 0.0, 0.0, 0.0]
        self.rotor_n = [0.0, 0.0, 0.0, 0.0]
        self.rate_cmd_rad_s = (0.0, 0.0, 0.0)
        self.collective_n = 0.0
        self.saturated = False
        self.reset()

    def reset(self, yaw_rad: float = 0.0) -> None:
        """Zero the integrators and the observer's estimates; hold heading `yaw_rad`
        (rad, from north)."""
        self.yaw_hold = yaw_rad
        self.iv = [0.0, 0.0, 0.0]
        self.ir = [0.0, 0.0, 0.0]
        # disturbance observer: residual acceleration (ENU, m/s^2) and wind (E, N; m/s)
        self.residual_m_s2 = [0.0, 0.0, 0.0]
        self.wind_m_s = [0.0, 0.0]
        self.thrust_est_n = 0.0
        self._a_thrust = (0.0, 0.0, 0.0)
        self._v_prev: tuple[float, float, float] | None = None
        self._w_prev: tuple[float, float, float] | None = None
        for i in range(4):
            self.throttle[i] = 0.0
            self.rotor_n[i] = 0.0
        self.saturated = False
        self.collective_n = 0.0
        self.rate_cmd_rad_s = (0.0, 0.0, 0.0)

    def idle(self) -> None:
        """Motors stopped on the ground: zero outputs, integrators and estimates."""
        self.reset(self.yaw_hold)

    def update(
        self,
        pos: tuple[float, float, float],
        vel: tuple[float, float, float],
        att: tuple[float, float, float],
        rates: tuple[float, float, float],
        ref_pos: tuple[float, float, float],
        ref_vel: tuple[float, float, float],
        ref_acc: tuple[float, float, float],
        *,
        near_ground: bool = False,
        on_ground: bool | None = None,
    ) -> None:
        """One control step from the state (ENU pos m, vel m/s; roll/pitch/yaw rad;
        body rates rad/s) and the reference (ENU pos, vel, acc).

        `near_ground` freezes the horizontal integrators and holds the tilt small at
        take-off and touch-down, when ground friction would wind them up; the tilt may
        still reach what holding against the learnt disturbance needs. `on_ground` (None:
        `near_ground`) says the gear may touch: the observer then learns nothing, since
        the ground's reaction and friction are no disturbance to carry into the air.
        """
        g = self.gains
        dt = self.dt_s
        m = self.mass_kg
        kd = self.kd
        kl = self.kl
        rx, ry, rz = self.residual_m_s2
        wx, wy = self.wind_m_s
        # 0. disturbance observer: what the last step's velocity change says that thrust
        # and gravity did not explain. Off the ground only: the gear's reaction and
        # friction are no disturbance to learn.
        vp = self._v_prev
        if on_ground is None:
            on_ground = near_ground
        if g.disturbance_observer and vp is not None and not on_ground:
            at = self._a_thrust
            dx = (vel[0] - vp[0]) / dt - at[0]
            dy = (vel[1] - vp[1]) / dt - at[1]
            dz = (vel[2] - vp[2]) / dt - at[2] + G
            # less the drag the model expects at the estimated air velocity
            ux, uy, uz = vel[0] - wx, vel[1] - wy, vel[2]
            su = math.sqrt(ux * ux + uy * uy + uz * uz)
            kr = self.residual_k
            ks = kd * su + kl
            rx += (dx + ks * ux - rx) * kr
            ry += (dy + ks * uy - ry) * kr
            rz += (dz + ks * uz - rz) * kr
            if kd or kl:
                # move the wind to explain the horizontal residual: a Gauss-Newton step
                # on the drag's slope kd (2|u| + floor) + kl, regularised where |u| -> 0
                kw = self.wind_k / (kd * (2.0 * su + g.wind_slope_floor_m_s) + kl)
                wx += rx * kw
                wy += ry * kw
                wn = math.hypot(wx, wy)
                if wn > g.max_wind_m_s:
                    wx *= g.max_wind_m_s / wn
                    wy *= g.max_wind_m_s / wn
                self.wind_m_s[0], self.wind_m_s[1] = wx, wy
            self.residual_m_s2[0], self.residual_m_s2[1], self.residual_m_s2[2] = rx, ry, rz
        self._v_prev = vel
        # 1. position P -> velocity command, velocity PI -> acceleration
        ex = ref_pos[0] - pos[0]
        ey = ref_pos[1] - pos[1]
        ez = ref_pos[2] - pos[2]
        cx = g.pos_xy_p * ex
        cy = g.pos_xy_p * ey
        ch = math.hypot(cx, cy)
        if ch > g.max_speed_correction_m_s:
            cx *= g.max_speed_correction_m_s / ch
            cy *= g.max_speed_correction_m_s / ch
        cz = max(-g.max_speed_correction_m_s, min(g.max_speed_correction_m_s, g.pos_z_p * ez))
        vz_cmd = ref_vel[2] + cz
        az_ref = ref_acc[2]
        ts = g.touchdown_speed_m_s
        if near_ground and vz_cmd < 0.0 and vel[0] * vel[0] + vel[1] * vel[1] > ts * ts:
            # still moving over the ground: touching down now would catch the gear and
            # tip the vehicle over, so hold the height until it has slowed down
            vz_cmd = 0.0
            az_ref = max(az_ref, 0.0)
        evx = ref_vel[0] + cx - vel[0]
        evy = ref_vel[1] + cy - vel[1]
        evz = vz_cmd - vel[2]
        ivx, ivy, ivz = self.iv
        ax = ref_acc[0] + g.vel_xy_p * evx + ivx
        ay = ref_acc[1] + g.vel_xy_p * evy + ivy
        az = az_ref + g.vel_z_p * evz + ivz
        # the drag the body will meet at the planned velocity through the estimated
        # air, and the residual the observer has seen: cancelled before they act
        qx, qy, qz = ref_vel[0] - wx, ref_vel[1] - wy, ref_vel[2]
        sq = math.sqrt(qx * qx + qy * qy + qz * qz)
        kq = kd * sq + kl
        cx_ff = kq * qx - rx
        cy_ff = kq * qy - ry
        ax += cx_ff
        ay += cy_ff
        az += kq * qz - rz
        # 2. thrust vector with tilt and thrust limits. The tilt limit holds for the
        # vehicle, not only for the command: tilted beyond it (by a gust's moment), the
        # command aims `tilt_recovery` times as far inside it. Near the ground the tilt
        # is held small, but never below what holding against the learnt disturbance
        # needs.
        phi, theta, psi = att
        sphi, cphi = math.sin(phi), math.cos(phi)
        sth, cth = math.sin(theta), math.cos(theta)
        r33 = cphi * cth  # cos(tilt) of the current thrust axis
        tan_tilt = self.tan_tilt
        if r33 < self.cos_tilt and g.tilt_recovery:
            over = math.acos(r33) - self.tilt_rad
            tan_tilt = math.tan(max(self.tilt_rad - g.tilt_recovery * over, 0.5 * self.tilt_rad))
        if near_ground:
            tan_tilt = min(tan_tilt, self.tan_ground + math.hypot(cx_ff, cy_ff) / G)
        fx, fy, fz, h_lim, v_lim = thrust_vector_limits(
            m * ax,
            m * ay,
            m * (az + G),
            tan_tilt=tan_tilt,
            max_thrust_n=self.max_total_n,
            min_up_n=0.25 * m * G,
        )
        lim = g.vel_i_limit_m_s2
        if not h_lim and not near_ground:
            ivx = max(-lim, min(lim, ivx + g.vel_xy_i * evx * dt))
            ivy = max(-lim, min(lim, ivy + g.vel_xy_i * evy * dt))
        if not v_lim:
            ivz = max(-lim, min(lim, ivz + g.vel_z_i * evz * dt))
        self.iv[0], self.iv[1], self.iv[2] = ivx, ivy, ivz

        # desired body z axis (down) in NED: opposite the thrust; NED = (N, E, D)
        fn, fe, fd = fy, fx, -fz
        fnorm = math.sqrt(fn * fn + fe * fe + fd * fd)
        b3n, b3e, b3d = -fn / fnorm, -fe / fnorm, -fd / fnorm
        cpsi, spsi = math.cos(self.yaw_hold), math.sin(self.yaw_hold)
        # b2 = normalize(b3 x b1c), b1c = (cos psi, sin psi, 0)
        b2n = -b3d * spsi
        b2e = b3d * cpsi
        b2d = b3n * spsi - b3e * cpsi
        b2norm = math.sqrt(b2n * b2n + b2e * b2e + b2d * b2d)
        b2n, b2e, b2d = b2n / b2norm, b2e / b2norm, b2d / b2norm
        b1n = b2e * b3d - b2d * b3e
        b1e = b2d * b3n - b2n * b3d
        b1d = b2n * b3e - b2e * b3n

        # current attitude, body -> NED (ZYX Euler)
        sps, cps = math.sin(psi), math.cos(psi)
        r11 = cth * cps
        r12 = sphi * sth * cps - cphi * sps
        r13 = cphi * sth * cps + sphi * sps
        r21 = cth * sps
        r22 = sphi * sth * sps + cphi * cps
        r23 = cphi * sth * sps - sphi * cps
        r31 = -sth
        r32 = sphi * cth

        # collective: the desired force along the current thrust axis
        collective = -(fn * r13 + fe * r23 + fd * r33)
        collective = max(collective, 0.1 * m * G)
        self.collective_n = collective
        if self._kl_per_root_n:  # the momentum drag grows with the thrust
            self.kl = self._kl_per_root_n * math.sqrt(max(collective, 0.0))

        # 3. attitude error e = 1/2 vee(Rd^T R - R^T Rd); only the needed entries
        m12 = b1n * r12 + b1e * r22 + b1d * r32
        m13 = b1n * r13 + b1e * r23 + b1d * r33
        m21 = b2n * r11 + b2e * r21 + b2d * r31
        m23 = b2n * r13 + b2e * r23 + b2d * r33
        m31 = b3n * r11 + b3e * r21 + b3d * r31
        m32 = b3n * r12 + b3e * r22 + b3d * r32
        e1 = 0.5 * (m32 - m23)
        e2 = 0.5 * (m13 - m31)
        e3 = 0.5 * (m21 - m12)
        mr, my = g.max_rate_rad_s, g.max_yaw_rate_rad_s
        wx = max(-mr, min(mr, -g.att_p * e1))
        wy = max(-mr, min(mr, -g.att_p * e2))
        wz = max(-my, min(my, -g.yaw_p * e3))
        self.rate_cmd_rad_s = (wx, wy, wz)

        # 4. rate PI -> angular acceleration -> torque
        p, q, r = rates
        erp, erq, err = wx - p, wy - q, wz - r
        irp, irq, irr = self.ir
        li = g.rate_i_limit_rad_s2
        jx, jy, jz = self.inertia
        wp = self._w_prev
        kdr = g.rate_d
        if kdr and wp is not None:
            apx = (p - wp[0]) / dt
            apy = (q - wp[1]) / dt
        else:
            apx = apy = 0.0
        self._w_prev = rates
        tx = jx * (g.rate_p * erp + irp - kdr * apx) + (jz - jy) * q * r
        ty = jy * (g.rate_p * erq + irq - kdr * apy) + (jx - jz) * p * r
        tz = jz * (g.yaw_rate_p * err + irr) + (jy - jx) * p * q

        # 5. mixer and throttle
        sat = self.mixer.allocate(collective, tx, ty, tz, self.rotor_n)
        if not sat:
            self.ir[0] = max(-li, min(li, irp + g.rate_i * erp * dt))
            self.ir[1] = max(-li, min(li, irq + g.rate_i * erq * dt))
            self.ir[2] = max(-li, min(li, irr + g.yaw_rate_i * err * dt))
        # a collective capped at the thrust share counts too: the rotors are at their limit
        self.saturated = sat or (v_lim and fz > m * G)
        a, b, c = self.thr_a, self.thr_b, self.thr_c
        thr = self.throttle
        total = 0.0
        for i, t in enumerate(self.rotor_n):
            t = max(t, 0.0)
            total += t
            thr[i] = min(1.0, a * math.sqrt(t) + b * t + c)
        # the thrust the motors will give over the next step (first-order lag) along
        # the current thrust axis, for the observer's next look
        te = self.thrust_est_n + (total - self.thrust_est_n) * self.motor_k
        self.thrust_est_n = te
        te /= m
        self._a_thrust = (-te * r23, -te * r13, te * r33)
