"""A straightforward numpy-per-step implementation of the simulation loop (the reference
``make bench`` compares cobot3d's scalar loop with). Same controller (tangent law 5.14),
servos, plant and operator as :func:`cobot3d.sim.simulate`, written the way one would
write it with small numpy arrays: matrices, np.linalg.solve, np.cross, np.clip."""

from __future__ import annotations

import math
import time

import numpy as np

from cobot3d.sim.runner import Simulation


def simulate_numpy(sim: Simulation, duration: float) -> tuple[np.ndarray, float]:
    """Run the tangent-controller loop for ``duration`` s; return (positions, wall time)."""
    robot, path, dt = sim.robot, sim.path, sim.dt
    p = robot.params
    cvt = np.array(p.cvt)
    X, Y = cvt[:, 0, :], cvt[:, 1, :]
    L1, L2, rho = p.L1, p.L2, p.rho
    G_R, G_T = sim.gains.G_R, sim.gains.G_T
    m = sim.motors
    theta = robot.inverse_kinematics(np.array(sim.start))
    s_p = path.closest(*sim.start) if sim.s_p0 is None else sim.s_p0
    tangent = np.array(path.evaluate(s_p)[3:6])
    n = round(duration / dt)
    laterals = np.array(sim.wander.sample(n, dt))

    def fk(th: np.ndarray) -> np.ndarray:
        s23, c23 = np.sin(th[1] + th[2]), np.cos(th[1] + th[2])
        w = L2 * s23 + L1 * np.cos(th[1])
        return np.array([L2 * c23 - L1 * np.sin(th[1]), np.sin(th[0]) * w, np.cos(th[0]) * w])

    def jac(th: np.ndarray) -> np.ndarray:
        s1, c1, s2, c2 = np.sin(th[0]), np.cos(th[0]), np.sin(th[1]), np.cos(th[1])
        s23, c23 = np.sin(th[1] + th[2]), np.cos(th[1] + th[2])
        x, w = L2 * c23 - L1 * s2, L2 * s23 + L1 * c2
        return np.array(
            [[0, -w, -L2 * s23], [c1 * w, s1 * x, s1 * L2 * c23], [-s1 * w, c1 * x, c1 * L2 * c23]]
        )

    def jb(th: np.ndarray) -> np.ndarray:
        s1, c1, s2, c2 = np.sin(th[0]), np.cos(th[0]), np.sin(th[1]), np.cos(th[1])
        return np.array([[-1, 0, rho * s2], [0, -c1, -rho * s1 * c2], [0, s1, -rho * c1 * c2]])

    def steer(th: np.ndarray, T: np.ndarray, prev: np.ndarray) -> np.ndarray:
        omega = jb(th) @ np.linalg.solve(jac(th), T)
        raw = np.arctan2(X @ omega, -(Y @ omega))
        return raw - np.pi * np.floor((raw - prev) / np.pi + 0.5)

    phi_cmd = steer(theta, tangent, np.zeros(3))
    angle, vel = phi_cmd.copy(), np.zeros(3)
    alpha = 1 - math.exp(-dt / m.tau) if m.tau > 0 else 1.0
    out = np.empty((n, 3))
    speed = 0.0
    t0 = time.perf_counter()
    for i in range(n):
        push = sim.speed(i * dt)
        meas_phi = angle if m.ideal else np.round(angle / m.resolution) * m.resolution
        R = fk(theta)
        out[i] = R
        ev = np.array(path.evaluate(s_p))
        s_p = path.wrap(s_p + (R - ev[:3]) @ ev[3:6])
        ev = np.array(path.evaluate(s_p))
        u = speed if speed > 0 else push
        Tc = ev[3:6] + (ev[6:9] - G_R * (R - ev[:3]) - G_T * (tangent - ev[3:6])) * u * dt
        new_cmd = steer(theta, Tc / np.linalg.norm(Tc), phi_cmd)
        rates, phi_cmd = (new_cmd - phi_cmd) / dt, new_cmd
        if m.ideal:
            angle = phi_cmd
        else:
            vc = np.clip(rates + m.kp * (phi_cmd - meas_phi), -m.rate_max, m.rate_max)
            dv = np.clip(alpha * (vc - vel), -m.accel_max * dt, m.accel_max * dt)
            angle = angle + (vel + 0.5 * dv) * dt
            vel = vel + dv
        d = np.cos(angle)[:, None] * X + np.sin(angle)[:, None] * Y
        crosses = np.array([np.cross(d[0], d[1]), np.cross(d[1], d[2]), np.cross(d[2], d[0])])
        norms = np.linalg.norm(crosses, axis=1)
        k = int(np.argmax(norms))
        axis = crosses[k] / norms[k]
        sigma = abs(np.linalg.det(d)) / norms[k]
        q = np.linalg.solve(jb(theta), axis)
        v = jac(theta) @ q
        nv = np.linalg.norm(v) * (1 if v @ tangent >= 0 else -1)
        tangent = v / nv
        speed = push / (1 + (sigma / sim.creep_sigma) ** 2)
        new_theta = theta + q * speed * dt / nv
        if sim.slip and push:
            lat = laterals[i] - (laterals[i] @ tangent) * tangent
            slip = sim.slip * push * dt * lat
            new_theta = new_theta + np.linalg.solve(jac(theta), slip)
            vel_h = speed * tangent + slip / dt
            speed = float(np.linalg.norm(vel_h))
            tangent = vel_h / speed
        theta = new_theta
    return out, time.perf_counter() - t0
