"""Controller, preset and unit names, and the rate floor: what the CLI's parser needs, without
importing python-control and scipy.signal (1.1 s of every command's start-up).  `registry`
re-exports them."""

CONTROLLERS = {
    "lqr": "LQR on (rate, angle), no integral action (python-control lqr / dlqr)",
    "lqir": "LQR with integral action on (rate, angle, integral) (lqr / dlqr)",
    "lqir-dg": "zero-sum game LQIR-DG: control against the worst-case input disturbance (paper eq. 21-25)",
    "lqir-dg-mimo": "LQIR-DG as one coupled MIMO game on 9 states, torque inputs (B couples roll and yaw via G4)",
    "lqir-dg-authors": "the authors' computation: open-loop Nash Riccati ODEs over 15 s, 4-state (rig files' gains)",
    "pid": "PID per axis with derivative filter and anti-windup (paper Table 12)",
    "adrc": "linear ADRC: extended-state observer, bandwidth parametrization",
    "dobc": "PID inner loop with a disturbance observer (Q-filter)",
}
PRESETS = ("twin", "paper")
#: the slowest controller rate designed for [Hz] (the rig runs at 50 Hz): below about 0.1 Hz
#: the pendulum mode grows by e^(k T) per tick and the sampled designs overflow
MIN_RATE_HZ = 1.0
GAMMA_SOURCES = ("model", "paper")
INPUT_UNITS = ("acceleration", "torque")
