#!/usr/bin/env python3
"""The paper's PID (eq. 15) as a Python controller: a port of the shipped Rust law
(`controller/src/pid.rs` and the PID half of `controller/src/paper.rs`), operation for
operation, so that a lockstep run with it commands the same forces as `asv simulate` with the
Rust PID, to the bit.

    asv run config/circular.toml --lockstep --controller-bin examples/python/pid_controller.py
    asv swap --bin examples/python/pid_controller.py        # into a running realtime loop

Copy it, change `PidLaw.command`, and swap your law in. The law reads the scenario's
`[controller]` table: `tau_max`, `derivative_bandwidth`, `bumpless_time_constant`, `gains`.
Its name in the log is `py-pid`; it continues a Rust `pid` (or another `py-pid`) from its
hand-over state exactly, and any other law from its last command.
"""

import math
import sys

import asv_node
from asv_node import Command, PidState, ssa, tracking_error

AXES = (0, 1, 2)
PSI = 2


class Pid:
    """The PID with its dynamic state: filtered derivative without kick, earth-frame x/y
    channels rotated into the body frame, per-axis saturation, conditional-integration
    anti-windup and a decaying take-over offset (`bias`)."""

    def __init__(self, dt, tau_max, derivative_bandwidth, bumpless_time_constant):
        self.dt = dt
        self.tau_max = tau_max
        if math.isinf(derivative_bandwidth):
            self.alpha = 1.0
        else:
            a = dt * derivative_bandwidth
            self.alpha = a / (1.0 + a)
        self.bias_decay = math.exp(-dt / bumpless_time_constant)
        self.state = PidState()

    def clone(self):
        p = Pid.__new__(Pid)
        p.dt, p.tau_max, p.alpha, p.bias_decay = self.dt, self.tau_max, self.alpha, self.bias_decay
        p.state = self.state.copy()
        return p

    def update_derivative(self, e):
        """The filtered error rate for error `e`; the first tick sees no derivative kick."""
        s = self.state
        for i in AXES:
            prev = s.previous_error[i] if s.has_previous else e[i]
            diff = ssa(e[i] - prev) if i == PSI else e[i] - prev
            raw = diff / self.dt
            s.derivative[i] += self.alpha * (raw - s.derivative[i])
        return tuple(s.derivative)

    def earth_command(self, e, de, gains):
        kp, ki, kd = gains
        integral = self.state.integral
        return [kp[i] * e[i] + ki[i] * integral[i] + kd[i] * de[i] for i in AXES]

    def unsaturated(self, e, de, psi, gains):
        """The body-frame command before saturation, bias included."""
        u = self.earth_command(e, de, gains)
        sn, cs = math.sin(psi), math.cos(psi)
        b = self.state.bias
        return [cs * u[0] + sn * u[1] + b[0], -sn * u[0] + cs * u[1] + b[1], u[2] + b[2]]

    def step(self, e, de, psi, gains):
        unsat = self.unsaturated(e, de, psi, gains)
        s = self.state
        u = self.earth_command(e, de, gains)
        tau = [0.0, 0.0, 0.0]
        clamped = [False, False, False]
        for i in AXES:
            lim = self.tau_max[i]
            x = unsat[i]
            tau[i] = -lim if x < -lim else (lim if x > lim else x)
            clamped[i] = tau[i] != x
        planar = clamped[0] or clamped[1]
        saturated = (planar, planar, clamped[2])
        for i in AXES:
            winding = saturated[i] and e[i] * u[i] > 0.0
            if not winding:
                s.integral[i] += e[i] * self.dt
        s.previous_error = list(e)
        s.has_previous = True
        for i in AXES:
            s.bias[i] *= self.bias_decay
        return tau

    def back_calculate_integrals(self, e, de, psi, gains, tau_applied):
        """Integrators such that the command equals `tau_applied` as far as `K_i` allows."""
        kp, ki, kd = gains
        sn, cs = math.sin(psi), math.cos(psi)
        u = [
            cs * tau_applied[0] - sn * tau_applied[1],
            sn * tau_applied[0] + cs * tau_applied[1],
            tau_applied[2],
        ]
        for i in AXES:
            self.state.integral[i] = (
                (u[i] - kp[i] * e[i] - kd[i] * de[i]) / ki[i] if ki[i] > 0.0 else 0.0
            )

    def seed_derivative(self, before, e, gap_ticks):
        """Reconstructs the filter across `gap_ticks` ticks nobody commanded (a restart)."""
        g = max(gap_ticks, 1)
        missed = float(g - 1)
        decay = (1.0 - self.alpha) ** missed
        s = self.state
        for i in AXES:
            total = e[i] - before.previous_error[i]
            if i == PSI:
                total = ssa(total)
            step = total / g
            raw = step / self.dt
            s.derivative[i] = raw + (before.derivative[i] - raw) * decay
            prev = before.previous_error[i] + step * missed
            s.previous_error[i] = ssa(prev) if i == PSI else prev
        s.has_previous = before.has_previous


class PidLaw(asv_node.Controller):
    """The fixed-gain PID as a loop controller."""

    name = "py-pid"
    #: Predecessors whose hand-over state is this law's own.
    SAME_LAW = ("pid", "py-pid")

    def __init__(self, scenario):
        self.make = lambda: Pid(
            scenario.dt,
            scenario.tau_max,
            scenario.derivative_bandwidth,
            scenario.bumpless_time_constant,
        )
        self.pid = self.make()
        g = scenario.gains
        self.gains = (g["kp"], g["ki"], g["kd"])
        self.log_gains = tuple(x for i in AXES for x in (g["kp"][i], g["ki"][i], g["kd"][i]))
        # The loop's error rate while in standby, for `resume` (the Rust RateObserver).
        self.observer = self.make()
        self.observed_k = None

    def command(self, eta_ref, eta):
        e = tracking_error(eta_ref, eta)
        de = self.pid.update_derivative(e)
        return self.pid.step(e, de, eta[2], self.gains)

    def step(self, input):
        return Command(self.command(input.eta_ref, input.eta), self.log_gains)

    def handover(self):
        return self.pid.state.freeze()

    def restore(self, handover):
        state = PidState.thaw(handover)
        if state is not None:
            self.pid.state = state
        return state is not None

    def preview_unsaturated(self, eta_ref, eta):
        probe = self.pid.clone()
        e = tracking_error(eta_ref, eta)
        de = probe.update_derivative(e)
        return probe.unsaturated(e, de, eta[2], self.gains)

    def take_over(self, previous, input):
        state = PidState.thaw(previous.handover)
        if previous.name in self.SAME_LAW and state is not None:
            self.pid.state = state
        else:
            self.start_bumpless(input.eta_ref, input.eta, previous.tau)

    def start_bumpless(self, eta_ref, eta, tau_applied):
        """First command = `tau_applied`: integrators back-calculated, the rest an offset."""
        e = tracking_error(eta_ref, eta)
        de = (0.0, 0.0, 0.0)
        self.pid.back_calculate_integrals(e, de, eta[2], self.gains, tau_applied)
        s = self.pid.state
        s.derivative = list(de)
        s.previous_error = list(e)
        s.has_previous = True
        s.bias = [0.0, 0.0, 0.0]
        have = self.preview_unsaturated(eta_ref, eta)
        s.bias = [tau_applied[i] - have[i] for i in AXES]

    def resume_from(self, eta_ref, eta, tau_applied, before, gap_ticks):
        e = tracking_error(eta_ref, eta)
        self.pid.state = PidState()
        self.pid.seed_derivative(before, e, gap_ticks)
        de = self.pid.clone().update_derivative(e)
        self.pid.back_calculate_integrals(e, de, eta[2], self.gains, tau_applied)
        have = self.preview_unsaturated(eta_ref, eta)
        self.pid.state.bias = [tau_applied[i] - have[i] for i in AXES]

    def seed(self, k, handover):
        state = PidState.thaw(handover)
        if state is not None and (self.observed_k is None or self.observed_k < k):
            self.observer.state = state
            self.observed_k = k

    def observe(self, input):
        e = tracking_error(input.eta_ref, input.eta)
        j = self.observed_k
        if j is not None and input.k <= j:
            return
        if j is not None:
            before = self.observer.state.copy()
            self.observer.seed_derivative(before, e, input.k - j)
        self.observer.update_derivative(e)
        self.observer.state.previous_error = list(e)
        self.observer.state.has_previous = True
        self.observed_k = input.k

    def resume(self, input, tau_applied):
        j = self.observed_k
        if j is not None and j < input.k:
            before = self.observer.state.copy()
            self.resume_from(input.eta_ref, input.eta, tau_applied, before, input.k - j)
        else:
            self.start_bumpless(input.eta_ref, input.eta, tau_applied)


if __name__ == "__main__":
    sys.exit(asv_node.run_controller(PidLaw))
