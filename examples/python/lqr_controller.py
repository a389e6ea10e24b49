#!/usr/bin/env python3
"""An LQR tracking controller for the ASV, with numpy: why a Python controller is worth it.

The vessel (`M ν̇ + C(ν)ν + D(ν)ν = τ`, `η̇ = R(ψ)ν`, docs/model.md) is feedback-linearised
by computed torque, which leaves every axis a double integrator in the tracking error
`e = η_d − η`: `ë = −a`, with `a` the earth-frame acceleration the law adds to the
reference's. The gains of `a` are not hand-tuned: they are the optimal state feedback of
the discrete-time LQR on that error system, augmented with the error's integral,

    x = [∫e, e, ė] per axis,   J = Σ xᵀ Q x + aᵀ R a,

from the Riccati equation solved at start-up with numpy (a structure-preserving doubling
iteration: quadratic convergence, no scipy needed). You tune it with weights, not gains:

    [external.lqr]
    q_integral = [0.5, 0.5, 1.0]   # weight of ∫e  (m² s², m² s², rad² s²)
    q_position = [16.0, 16.0, 81.0]  # weight of e   (1/m², 1/m², 1/rad²)
    q_rate = [0.0, 0.0, 0.0]       # weight of ė
    r = [1.0, 1.0, 1.0]            # weight of a   (s⁴/m², s⁴/m², s⁴/rad²)

(`q_position / r = ω⁴` gives a closed-loop bandwidth of about ω rad/s on that axis.)

    asv run config/circular.toml --lockstep --controller-bin examples/python/lqr_controller.py

Its name in the log is `lqr`. Taking over from another law, it starts from that law's last
command and lets the difference decay (the scenario's `controller.bumpless_time_constant`);
its hand-over state is its integral and that offset, so one `lqr` continues another exactly.
"""

import math
import sys

import numpy as np

import asv_node
from asv_node import Command, Handover, layout_id, tracking_error

#: The table the weights live in, and their defaults (the docstring's values).
SETTINGS = {
    "q_integral": [0.5, 0.5, 1.0],
    "q_position": [16.0, 16.0, 81.0],
    "q_rate": [0.0, 0.0, 0.0],
    "r": [1.0, 1.0, 1.0],
}


def dare(a, b, q, r, tol=1e-12, max_iter=100):
    """The stabilising solution P of the discrete algebraic Riccati equation
    `P = AᵀPA − AᵀPB (R + BᵀPB)⁻¹ BᵀPA + Q`, by structure-preserving doubling."""
    n = a.shape[0]
    g = b @ np.linalg.solve(r, b.T)
    h = q.copy()
    ak = a.copy()
    eye = np.eye(n)
    for _ in range(max_iter):
        w = eye + g @ h
        wa = np.linalg.solve(w, ak)
        wg = np.linalg.solve(w, g)
        h_next = h + ak.T @ h @ wa
        g = g + ak @ wg @ ak.T
        ak = ak @ wa
        if np.max(np.abs(h_next - h)) <= tol * max(1.0, np.max(np.abs(h_next))):
            return h_next
        h = h_next
    raise asv_node.BadInput("external.lqr: the Riccati iteration did not converge; check the weights")


def lqr_gains(dt, q_integral, q_position, q_rate, r):
    """Per axis, the feedback `a = −K [∫e, e, ė]` of the discretised error system
    `ë = −a` (zero-order hold on `a` over one tick)."""
    gains = []
    a = np.array([[1.0, dt, dt * dt / 2.0], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    b = np.array([[-(dt**3) / 6.0], [-(dt**2) / 2.0], [-dt]])
    for i in range(3):
        q = np.diag([q_integral[i], q_position[i], q_rate[i]])
        p = dare(a, b, q, np.array([[r[i]]]))
        k = np.linalg.solve(np.array([[r[i]]]) + b.T @ p @ b, b.T @ p @ a)
        gains.append(k[0])
    return np.array(gains)  # 3 axes × [k_I, k_e, k_ė]


class Vessel:
    """Fossen's 3-DoF model of the scenario's vessel: M, C(ν), D(ν) (docs/model.md)."""

    def __init__(self, v):
        am, d = v["added_mass"], v["damping"]
        m, iz, xg = v["m"], v["iz"], v["xg"]
        self.m, self.xg, self.am, self.d = m, xg, am, d
        m_rb = np.array([[m, 0.0, 0.0], [0.0, m, m * xg], [0.0, m * xg, iz]])
        m_a = -np.array(
            [[am["x_udot"], 0.0, 0.0], [0.0, am["y_vdot"], am["y_rdot"]], [0.0, am["n_vdot"], am["n_rdot"]]]
        )
        self.mass = m_rb + m_a

    def coriolis_damping(self, nu):
        """`C(ν)ν + D(ν)ν`."""
        u, v, r = nu
        m, xg, am, d = self.m, self.xg, self.am, self.d
        c13 = -m * (xg * r + v) + am["y_vdot"] * v + 0.5 * (am["y_rdot"] + am["n_vdot"]) * r
        c23 = m * u - am["x_udot"] * u
        c = np.array([[0.0, 0.0, c13], [0.0, 0.0, c23], [-c13, -c23, 0.0]])
        au, av, ar = abs(u), abs(v), abs(r)
        dm = np.array(
            [
                [-d["x_u"] - d["x_uu"] * au, 0.0, 0.0],
                [0.0, -d["y_v"] - d["y_vv"] * av - d["y_rv"] * ar, -d["y_r"] - d["y_vr"] * av - d["y_rr"] * ar],
                [0.0, -d["n_v"] - d["n_vv"] * av - d["n_rv"] * ar, -d["n_r"] - d["n_vr"] * av - d["n_rr"] * ar],
            ]
        )
        n = np.array(nu)
        return c @ n + dm @ n


class LqrLaw(asv_node.Controller):
    name = "lqr"

    def __init__(self, scenario):
        t = scenario.external("lqr", SETTINGS) if "lqr" in scenario.external_names() else dict(SETTINGS)
        w = {k: scenario.external_vector("lqr", t, k, positive=(k == "r")) for k in SETTINGS}
        self.dt = scenario.dt
        self.k = lqr_gains(self.dt, w["q_integral"], w["q_position"], w["q_rate"], w["r"])
        self.vessel = Vessel(scenario.vessel())
        self.tau_max = np.array(scenario.tau_max)
        self.decay = math.exp(-self.dt / scenario.bumpless_time_constant)
        self.integral = np.zeros(3)
        self.bias = np.zeros(3)
        self.seeded = None
        # Logged as kp, ki, kd per axis: the LQR's gains on e, ∫e and ė.
        self.log_gains = tuple(
            float(x) for i in range(3) for x in (-self.k[i, 1], -self.k[i, 0], -self.k[i, 2])
        )

    def demand(self, input):
        """The force the law asks for (before the offset and saturation), and the error."""
        psi = input.eta[2]
        c, s = math.cos(psi), math.sin(psi)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        nu = np.array(input.nu)
        e = np.array(tracking_error(input.eta_ref, input.eta))
        de = np.array(input.eta_ref_dot) - rot @ nu
        x = np.stack([self.integral, e, de], axis=1)  # 3 × [∫e, e, ė]
        a = -np.einsum("ij,ij->i", self.k, x)
        acc = np.array(input.eta_ref_ddot) + a
        # ν̇* = Rᵀ(acc − Ṙν) with Ṙ = R S(r): Rᵀ acc − S(r) ν.
        r = input.nu[2]
        nu_dot = rot.T @ acc - np.array([-r * nu[1], r * nu[0], 0.0])
        tau = self.vessel.mass @ nu_dot + self.vessel.coriolis_damping(input.nu)
        return tau, e

    def step(self, input):
        tau, e = self.demand(input)
        want = tau + self.bias
        out = np.clip(want, -self.tau_max, self.tau_max)
        # Integrate only while the command is not held at a limit (no windup).
        if np.all(out == want):
            self.integral += e * self.dt
        self.bias *= self.decay
        return Command(tuple(float(x) for x in out), self.log_gains)

    # The hand-over block: layout `lqr ` v1, the integral then the offset (6 doubles).
    LAYOUT, VERSION, FORMAT = layout_id(b"lqr "), 1, "<6d"

    def handover(self):
        return Handover.pack(self.LAYOUT, self.VERSION, self.FORMAT, *self.integral, *self.bias)

    def thaw(self, handover):
        """(integral, offset) from a block of this law's layout, else `None`."""
        v = handover.unpack(self.LAYOUT, self.VERSION, self.FORMAT)
        return None if v is None else (np.array(v[:3]), np.array(v[3:]))

    def restore(self, handover):
        state = self.thaw(handover)
        if state is not None:
            self.integral, self.bias = state
        return state is not None

    def seed(self, k, handover):
        """Follows the newest command the plant applied: its tick, and its integral when it
        was this law's (a failed instance's), so that a restart continues it; a newer
        command of another law forgets it."""
        if self.seeded is None or self.seeded[0] < k:
            state = self.thaw(handover)
            self.seeded = (k, None if state is None else state[0])

    def resume(self, input, tau_applied):
        """After this law's own failure the integral continues (from `seed`); a foreign
        predecessor's is not taken over. The first command is `tau_applied`."""
        own = self.seeded is not None and self.seeded[1] is not None and self.seeded[0] < input.k
        self.integral = self.seeded[1].copy() if own else np.zeros(3)
        self.bias = np.zeros(3)
        tau, _ = self.demand(input)
        self.bias = np.array(tau_applied) - tau


if __name__ == "__main__":
    sys.exit(asv_node.run_controller(LqrLaw))
