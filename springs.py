"""Parallel springs on the Go1's sagittal joints (paper Appendix A), pure numpy.

A spring sits beside each thigh and calf motor and acts on the *measured* joint angle:

    tau_s = -k (q - q0) - c qdot          (Appendix A writes k (q_ref - q0) + c qdot_ref: the commanded
                                           angle, and the opposite sign convention; a physical
                                           spring feels the measured angle and pushes back)

It is compression-only: the thigh spring pushes back only while q >= q0 (thigh swung back past
its rest angle, i.e. the leg crouched), the calf spring only while q <= q0 (knee folded past its
rest angle). On the other side k = c = 0. The spring torque is added to the clipped motor torque
and is itself not clipped. At the homing calf angle -pi/2, 0.3 rad past the calf's rest angle, the
calf spring (k 30 N m/rad) is preloaded with 30 * 0.3 = +9 N m.

Joint order is the robot's: FR, FL, RR, RL legs, each (hip, thigh, calf), 12 joints in all.

    python springs.py           # prints the torque-angle curve of thigh and calf
"""
import math
from dataclasses import dataclass

import numpy as np

N_JOINTS = 12
HIP, THIGH, CALF = 0, 1, 2  # position of a joint inside its leg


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
    """Compression-only parallel springs for the 12 joints, vectorised."""

    def __init__(self, params=None):
        self.set_params(params or SpringParams())

    def set_params(self, params):
        self.params = params
        p = params
        self.k = (p.k_hip, p.k_thigh, p.k_calf) * 4  # (12,) [N m/rad]
        self.q0 = (p.q0_hip, p.q0_thigh, p.q0_calf) * 4  # (12,) [rad]
        self.c = (p.c if p.k_hip > 0 else 0.0, p.c, p.c) * 4  # (12,) [N m s/rad]
        # +1: active while q >= q0 (hip, thigh); -1: active while q <= q0 (calf)
        self.side = (1.0, 1.0, -1.0) * 4
        self._rows = tuple(zip(self.k, self.c, self.q0, self.side))

    def torque(self, q, qdot):
        """Spring torque [N m], a list of 12, for measured angles q and velocities qdot (12 each).

        Plain Python on purpose: for 12 joints at 1 kHz it is several times faster than numpy.
        """
        return [(-k * (qi - q0) - c * qdi) if s * (qi - q0) >= 0.0 else 0.0  # compressed side only
                for qi, qdi, (k, c, q0, s) in zip(q, qdot, self._rows)]


def main():
    springs = Springs()
    print("angle [rad]   thigh tau [N m]   calf tau [N m]   (qdot = 0)")
    for q_thigh, q_calf in zip(np.linspace(0.0, 1.6, 9), np.linspace(-2.6, -0.9, 9)):
        q = np.tile([0.0, q_thigh, q_calf], 4)
        tau = springs.torque(q, np.zeros(N_JOINTS))
        print(f"thigh {q_thigh:5.2f} -> {tau[THIGH]:7.2f}     calf {q_calf:5.2f} -> {tau[CALF]:7.2f}")
    q_home = np.tile([0.0, math.pi / 4, -math.pi / 2], 4)
    print(f"calf preload at homing: {springs.torque(q_home, np.zeros(12))[CALF]:+.2f} N m")


if __name__ == "__main__":
    main()
