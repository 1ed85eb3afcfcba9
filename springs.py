"""Parallel springs on the Go1's sagittal joints (paper Appendix A), plain Python and numpy.

A spring sits beside each thigh and calf motor and acts on the *measured* joint angle, tau_s = -k (q - q0) - c qdot
(not in the paper, whose k (q_ref - q0) + c qdot_ref takes the commanded angle and the opposite sign, because a
physical spring feels the measured angle and pushes back). It is compression-only: the thigh spring acts only while
q >= q0 (thigh swung back past its rest angle, the leg crouched), the calf spring only while q <= q0 (knee folded past
its rest angle); elsewhere k = c = 0. Its torque is added to the clipped motor torque, itself unclipped. At the homing
calf angle -pi/2, 0.3 rad past the calf's rest angle, the calf spring (k 30 N m/rad) is preloaded with 9 N m.
Joints in the robot's order: FR, FL, RR, RL legs, each (hip, thigh, calf).

    python springs.py           # prints the torque-angle curve of thigh and calf
"""
import math
from dataclasses import dataclass

import numpy as np


@dataclass
class SpringParams:
    """Stiffness, damping and rest angle per joint type; hip spring off by default."""

    k_hip: float = 0.0  # [N m/rad] the authors' code also had 20 here; off as in the paper
    k_thigh: float = 20.0  # [N m/rad]
    k_calf: float = 30.0  # [N m/rad]
    c: float = 0.3  # [N m s/rad] damping of every active spring
    q0_hip: float = 0.0  # [rad]
    q0_thigh: float = math.pi / 4  # [rad]
    q0_calf: float = -math.pi / 2 + 0.3  # [rad]

    def scaled(self, k_scale=1.0, c_scale=1.0):
        """A copy with stiffness and damping multiplied (domain randomisation)."""
        return SpringParams(self.k_hip * k_scale, self.k_thigh * k_scale, self.k_calf * k_scale,
                            self.c * c_scale, self.q0_hip, self.q0_thigh, self.q0_calf)


class Springs:
    """Compression-only parallel springs for the 12 joints."""

    def __init__(self, params=None):
        p = params or SpringParams()
        # per joint, in the robot's order: (k [N m/rad], c [N m s/rad], q0 [rad], side), side +1 where the spring is
        # active while q >= q0 (hip, thigh), -1 while q <= q0 (calf); the hip is damped only with a hip spring
        self._rows = ((p.k_hip, p.c if p.k_hip > 0 else 0.0, p.q0_hip, 1.0), (p.k_thigh, p.c, p.q0_thigh, 1.0),
                      (p.k_calf, p.c, p.q0_calf, -1.0)) * 4

    def torque(self, q, qdot):
        """Spring torque [N m], a list of 12, for measured angles q and velocities qdot (12 each). Plain Python
        on purpose: for 12 joints at 1 kHz it is several times faster than numpy."""
        return [(-k * (qi - q0) - c * qdi) if s * (qi - q0) >= 0.0 else 0.0  # compressed side only
                for qi, qdi, (k, c, q0, s) in zip(q, qdot, self._rows)]


if __name__ == "__main__":
    springs, still = Springs(), np.zeros(12)  # qdot = 0; tau[1], tau[2]: the FR leg's thigh and calf
    print("angle [rad]   thigh tau [N m]   calf tau [N m]   (qdot = 0)")
    for q_thigh, q_calf in zip(np.linspace(0.0, 1.6, 9), np.linspace(-2.6, -0.9, 9)):
        tau = springs.torque(np.tile([0.0, q_thigh, q_calf], 4), still)
        print(f"thigh {q_thigh:5.2f} -> {tau[1]:7.2f}     calf {q_calf:5.2f} -> {tau[2]:7.2f}")
    tau = springs.torque(np.tile([0.0, math.pi / 4, -math.pi / 2], 4), still)  # the homing pose
    print(f"calf preload at homing: {tau[2]:+.2f} N m")
