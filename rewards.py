"""Reward terms of the paper (Sec. III-D, Tables III and IV; pronk and back-flip: Appendix B), pure numpy: each reward
is a total and a dict of its named terms, logged and tested without PyBullet; the constants are in STAGE1 and STAGE2.

Kernel (Eq. (3)): g(x) = a exp(-b |x|); stage 1's pitch and drift use a exp(-x^2 / b), as the authors' code did.
Normalisation (Eq. (4)): h_n = clip(h_bar / h_max, 0, 1), d_n likewise; h_bar is the trunk's rise over its start
height in stage 1, its largest absolute height in stage 2.
Stage 1 is sparse: 0 while the episode runs, r_end + r_bonus when it ends (Eq. (5)-(7)). Stage 2 is dense:
r_h + r_c + r_d + r_s + r_theta every step (the single jumps' r_d: once, at the first touchdown), plus 2r_bonus at
the end (Eq. (8)-(12)).
"""
import math

import numpy as np

# --- Table III: stage-1 (ARS) constants ----------------------------------------------------------
STAGE1 = {
    "jump_in_place": dict(h_max=0.9,  # h_f [m] cap on the trunk's rise over its start height
                          a_theta=0.3, b_theta=0.0225,  # pitch kernel a exp(-theta^2 / b) (authors' code; b = 0.15^2)
                          a_d=0.05, b_d=0.05,  # drift kernel a exp(-d^2 / b) on the largest |x - x0| [m]
                          c_h=0.7, b=0.1, q=0.08, m=0.064),  # height weight c_h; bonus b, penalty q + m h_n (Eq. (6))
    "jump_forward": dict(h_max=0.3, a_theta=0.25, b_theta=0.0225, d_max=1.3, c_d=0.5,  # h_f, d_f [m]; c_d weighs d_n
                         c_h=0.25,  # Table III prints 25, a typo: the authors' code has 0.25 (25 swamps the rest)
                         b=0.1, q=0.08, m=0.096),  # Eq. (7)'s bonus and penalty, on h_n + d_n
    # --- Appendix B: pronk and back-flip (structure from the paper, constants as marked) ------------
    # pronk: p_sj = w_h h_n + w_d d_n per jump, the authors' 0.3 min(apex, 0.45)/0.45 + 0.7 min(d, 0.6)/0.6 [m]
    "pronk": dict(w_h=0.3, h_max=0.45, w_d=0.7, d_max=0.6, good=0.7,  # a jump with p_sj >= good counts in c_j (authors)
                  # chosen here (the paper gives no values): the weights of r_avg and of the total
                  a_theta=0.3, b_theta=0.0225, w_t=0.5, w_s=0.5, k=0.5, w_avg=1.0, w_max=0.5, w_c=0.1, b=0.2),
    # back-flip, the authors': h = clip(max z - 0.3, 0, 0.4) / 0.4, theta_n = max backward pitch / (2 pi),
    # R = 0.4 theta_n + 0.4 h + h theta_n + b. Changed here from their b = 0.2 without early termination, because it
    # scored a flip onto a knee nearly as high as a landed one: the paper's "bonus if the episode ends successfully",
    # b = 1.0 only when the flip lands (go1_env's success; NOTES: "Back-flip")
    "backflip": dict(z_ref=0.3, h_max=0.4, w_h=0.4, w_theta=0.4, w_h_theta=1.0, b=1.0, b_landed_only=True),
}

# --- Table IV: stage-2 (PPO) constants -----------------------------------------------------------
# Changed here from Table IV where a comment gives its value (NOTES: "Rewards: where they depart from Tables III/IV"):
# its r_h from h_min 0.29 m pays the standing robot (0.33 m) at every step, more than a jump earns; h_min 0.45 clears
# any stance. Both single jumps pay r_d once, at the first touchdown: paid every step, jump in place's was too small
# to hold the landing point, and jump forward's taught hopping. Jump in place: a_d exp(-b_d d) h_n, d = |x - x0| then,
# h_n the jump's height over h_min; jump forward: k_d times the first flight's length.
STAGE2 = {
    "jump_in_place": dict(a_h=0.05, h_min=0.45, h_max=1.3,  # r_h on trunk height z [m] (Table IV: a_h 0.01, h_min 0.29)
                          a_c=1.5e-4, f_min=800.0,  # r_c on the force per foot in contact [N]
                          a_d=3.0, b_d=5.0,  # r_d = g_d(d), d = horizontal drift [m] (Table IV: 6.5e-4, 40)
                          a_s=3e-3, b_s=0.1,  # r_s = g_s(|delta tau|) [N m]
                          a_theta=4.2e-3, b_theta=26.0,  # r_theta = g_theta(theta) [rad]
                          m=0.25,  # end penalty -m h_bar on early termination
                          d_at_touchdown=True),  # r_d paid once, at the first touchdown (Eq. (11): every step)
    "jump_forward": dict(a_h=0.02, h_min=0.45, h_max=1.1, a_c=1.2e-4, f_min=800.0,  # Table IV: a_h 6.5e-3, h_min 0.29
                         k_d=3.0, d_max=2.0,  # r_d = k_d clip(d, 0, d_max) (Table IV: k_d 1.52e-2 a step, d_max 1.3)
                         a_s=3e-3, b_s=0.1, a_theta=4.2e-3, b_theta=26.0,
                         b=0.025,  # end bonus b (h_bar + d_bar) without early termination
                         d_at_touchdown=True),  # r_d paid once, at the first touchdown (Eq. (11): every step)
    # --- Appendix B: pronk and back-flip (structure from the paper, constants as marked) ------------
    # the pronk, its constants chosen here: r_j pays the jumps (low, even ones: p_sj's caps), r_h only up to h_max,
    # r_theta the trunk's tilt (pitch and roll: its falls were rolls), an end bonus of about two good jumps
    # (NOTES: "Before the final retraining", the pronk)
    "pronk": dict(a_h=0.01, h_min=0.45, h_max=0.6,  # r_h from 0.45 m (from 0.29 m standing is paid)
                  a_c=1.2e-4, f_min=800.0, a_s=3e-3, b_s=0.1,
                  a_theta=0.02, b_theta=26.0,  # r_theta = g_theta(tilt), 5x jump forward's a_theta
                  a_p=2e-3, b_p=0.05,  # r_p = g_p(E), E the step's joint work [J]
                  w_j=4.0, l_j=0.5, good=0.7,  # r_j per landed jump with p_sj >= good (the authors' good jump)
                  rise_min=0.10,  # [m] r_j counts a jump rising this much over the start, the metrics' pronk jump
                  p_rise_max=0.15, p_d_max=0.4,  # [m] p_sj's caps on a jump's rise and length (STAGE1's: 0.45, 0.6)
                  b=10.0, m=10.0),  # end: bonus b without early termination, else -m (1 - t_n)
    "backflip": dict(a_h=6.5e-3, h_min=0.29, h_max=1.2, a_c=1.2e-4, f_min=800.0, a_s=3e-3, b_s=0.1,
                     a_theta=1e-2,  # r_theta = a_theta theta_n: proportional to the backward rotation (chosen here)
                     w_bonus=1.0),  # end bonus w_bonus h_bar theta_n without early termination (chosen here)
}

# the tasks whose stage-2 r_bonus is paid when the time limit is reached: for them the time limit ends the task
TIME_LIMIT_BONUS = ("jump_forward", "pronk", "backflip")


# --- shared helpers ------------------------------------------------------------------------------
def kernel(x, a, b):
    """g(x) = a exp(-b |x|), Eq. (3)."""
    return a * math.exp(-b * abs(x))


def gauss_kernel(x, a, b):
    """a exp(-x^2 / b): the form the authors' code used for stage 1's pitch and drift."""
    return a * math.exp(-x * x / b)


def normalise(x, x_max):
    """clip(x / x_max, 0, 1), Eq. (4)."""
    return min(max(x / x_max, 0.0), 1.0)


# --- stage 1: sparse end-of-episode rewards ------------------------------------------------------
def stage1_reward(task, rise, theta_bar, drift, forward, early, apex_rises=(), jump_distances=(), t_n=1.0,
                  max_z=0.0, back_pitch=0.0, landed=False, c=None):
    """Sparse stage-1 reward at the episode's end: (total, terms); c: the constants (default STAGE1[task]). The
    episode's largest: rise of the trunk over its start (h_bar) [m], |pitch| [rad], |x - x0| (jump in place's d) and
    x - x0 (jump forward's d_bar) [m]; early: ended by early termination. Pronk: apex rise and distance per counted
    jump [m], t_n = time / time limit; back-flip: max z [m], largest backward rotation [rad], landed: it succeeded."""
    c = STAGE1[task] if c is None else c
    if task == "pronk":
        terms = stage1_reward_pronk(apex_rises, jump_distances, theta_bar, t_n, early, c)
    elif task == "backflip":
        terms = stage1_reward_backflip(max_z, back_pitch, early, landed, c)
    else:  # the jumps: r_end = [g_theta(theta_bar) + r_d + c_h] h_n; r_bonus = b x, or -(q + m x) if early
        h_n = normalise(rise, c["h_max"])
        if task == "jump_in_place":  # Eq. (6): r_d = g_d(d), x = h_n. Not in the paper: the drift enters the kernel
            # in metres, as the authors' code did, because Table III gives no d_max for jumping in place.
            r_d, x = gauss_kernel(drift, c["a_d"], c["b_d"]), h_n
        else:  # Eq. (7): r_d = c_d d_n, x = h_n + d_n
            d_n = normalise(forward, c["d_max"])
            r_d, x = c["c_d"] * d_n, h_n + d_n
        terms = {"r_end": (gauss_kernel(theta_bar, c["a_theta"], c["b_theta"]) + r_d + c["c_h"]) * h_n,
                 "r_bonus": -(c["q"] + c["m"] * x) if early else c["b"] * x}
    return sum(terms.values()), terms


# --- Appendix B: the pronk's and the back-flip's stage-1 rewards ---------------------------------
def p_single_jump(apex_rise, distance, c):
    """Eq. (13): p_sj = w_h h_n + w_d d_n for one jump (Appendix B-1)."""
    return c["w_h"] * normalise(apex_rise, c["h_max"]) + c["w_d"] * normalise(distance, c["d_max"])


def jump_entropy(p):
    """S(p_j): entropy of the jumps' p normalised to sum 1, over log n: 1 if all are alike, 0 for < 2 or all-zero."""
    p = np.asarray(p, dtype=float)
    if p.size < 2 or p.sum() <= 0.0:
        return 0.0
    q = p[p > 0] / p.sum()
    return float(-(q * np.log(q)).sum() / math.log(p.size))


def stage1_reward_pronk(apex_rises, jump_distances, theta_bar, t_n, early, c):
    """Eq. (14): 1r_pronk = w_avg r_avg + w_max p_max + w_c c_j + b, r_avg = p_avg [g_theta(theta_bar) + w_t t_n
    + w_s S(p_j) + k] (Appendix B-1)."""
    p = [p_single_jump(h, d, c) for h, d in zip(apex_rises, jump_distances)]
    p_avg = float(np.mean(p)) if p else 0.0
    r_avg = p_avg * (gauss_kernel(theta_bar, c["a_theta"], c["b_theta"]) + c["w_t"] * t_n
                     + c["w_s"] * jump_entropy(p) + c["k"])
    return {"r_avg": c["w_avg"] * r_avg, "r_max": c["w_max"] * (max(p) if p else 0.0),
            "r_count": c["w_c"] * sum(pi >= c["good"] for pi in p), "r_bonus": 0.0 if early else c["b"]}


def stage1_reward_backflip(max_z, back_pitch, early, landed, c):
    """Eq. (16): 1r_flip = w_h h + w_theta theta_n + w_h_theta h theta_n + b (Appendix B-2), the authors' h; b without
    early termination, and with b_landed_only only if the flip landed."""
    h, theta_n = normalise(max_z - c["z_ref"], c["h_max"]), normalise(back_pitch, 2 * math.pi)
    paid = not early and (landed or not c.get("b_landed_only"))
    return {"r_h": c["w_h"] * h, "r_theta": c["w_theta"] * theta_n, "r_h_theta": c["w_h_theta"] * h * theta_n,
            "r_bonus": c["b"] if paid else 0.0}


# --- stage 2: dense per-step rewards (Eq. (8)-(12)) ----------------------------------------------
def r_h(h, c):
    """Eq. (9): a_h h if h_min <= h <= h_max, else 0."""
    return c["a_h"] * h if c["h_min"] <= h <= c["h_max"] else 0.0


def r_c(f, c):
    """Eq. (10): -a_c f if f >= f_min, else 0 (the whole force once past the threshold); f: the force per foot in
    contact (go1_env passes the control step's peak of it) [N]."""
    return -c["a_c"] * f if f >= c["f_min"] else 0.0


def r_d_jip(d, h_bar, c):
    """Eq. (11), jump in place: g_d(d), stay where you started; 0 where d is None. With d_at_touchdown (changed
    here, see STAGE2) it is paid once, scaled by the jump's height over h_min."""
    h_n = normalise(h_bar - c["h_min"], c["h_max"] - c["h_min"]) if c.get("d_at_touchdown") else 1.0
    return 0.0 if d is None else kernel(d, c["a_d"], c["b_d"]) * h_n


def r_d_jf(d, c):
    """Eq. (11), jump forward: k_d d, d clipped to [0, d_max]: go forward; 0 where d is None (not paid)."""
    return 0.0 if d is None else c["k_d"] * min(max(d, 0.0), c["d_max"])


def r_s(delta_tau, c):
    """g_s(|delta tau|) (after Eq. (11)): smooth torques; delta_tau (6,) torque change between policy steps [N m]."""
    return kernel(float(np.linalg.norm(delta_tau)), c["a_s"], c["b_s"])


def r_theta(theta, c):
    """g_theta(theta) (after Eq. (11)): keep the trunk level."""
    return kernel(theta, c["a_theta"], c["b_theta"])


def stage2_reward(task, h, f, drift, forward, delta_tau, theta, done, early, h_bar, d_bar, energy=0.0,
                  landed_jumps=None, back_pitch=0.0, max_back_pitch=0.0, t_n=0.0, tilt=0.0, c=None):
    """Dense stage-2 reward of one policy step: (total, terms), Eq. (8); c: the constants (default STAGE2[task]).
    Now: trunk height h, r_d's drift and forward (None: not paid) [m], f the control step's peak of the force per foot
    in contact [N], delta_tau (6,) [N m], pitch theta [rad]; done: the last step; early: ended by early termination;
    h_bar, d_bar: the largest height and the bonus's distance [m]. Pronk: the step's energy [J]; on the step a jump
    lands, landed_jumps = [(apex rise, distance), ...] so far, t_n = time / time limit, tilt the trunk's angle from
    upright, pitch and roll [rad]. Back-flip: the backward rotation now and its largest so far [rad]."""
    c = STAGE2[task] if c is None else c
    # Appendix B-2: the back-flip's r_theta pays a_theta theta_n, theta_n = clip(backward rotation / 2 pi, 0, 1);
    # the pronk's keeps the trunk upright, its tilt in place of the pitch
    theta_term = (c["a_theta"] * normalise(back_pitch, 2 * math.pi) if task == "backflip" else
                  r_theta(tilt if task == "pronk" else theta, c))
    terms = {"r_h": r_h(h, c), "r_c": r_c(f, c), "r_s": r_s(delta_tau, c), "r_theta": theta_term}
    if task == "backflip":  # Appendix B-2: no r_d; the bonus of Eq. (17)
        terms["r_bonus"] = c["w_bonus"] * h_bar * normalise(max_back_pitch, 2 * math.pi) if done and not early else 0.0
    elif task == "jump_in_place":  # Eq. (12): the end penalty -m h_bar on early termination
        terms |= {"r_d": r_d_jip(drift, h_bar, c), "r_bonus": -c["m"] * h_bar if done and early else 0.0}
    else:  # Eq. (12): the end bonus b (h_bar + d_bar) without early termination
        if task == "pronk":  # Eq. (15): r_p and r_j in r_d's place; the bonus b, or a fall's cost -m (1 - t_n)
            terms |= {"r_p": r_p(energy, c), "r_j": r_j(pronk_jumps(landed_jumps, c), c),
                      "r_bonus": (-c["m"] * (1.0 - t_n) if early else c["b"]) if done else 0.0}
        else:
            terms |= {"r_d": r_d_jf(forward, c), "r_bonus": c["b"] * (h_bar + d_bar) if done and not early else 0.0}
    return sum(terms.values()), terms


# --- Appendix B-1: the pronk's stage-2 terms -----------------------------------------------------
def r_p(energy, c):
    """Eq. (15): g_p(E) (Appendix B-1), E the step's joint work, sum |tau qdot| dt over the joints [J]: the paper's
    actuator energy, with the spring torque in tau (the joint's whole torque, as go1_env sums it)."""
    return kernel(energy, c["a_p"], c["b_p"])


def pronk_jumps(landed_jumps, c):
    """p_sj (Eq. (13), STAGE1's weights, c's caps) of the landed jumps that rise rise_min, if the one landing now
    does; else [] (no r_j). landed_jumps: [(apex rise, length), ...] [m] on the step a jump lands, else None."""
    if not landed_jumps or landed_jumps[-1][0] < c["rise_min"]:
        return []
    caps = STAGE1["pronk"] | dict(h_max=c["p_rise_max"], d_max=c["p_d_max"])
    return [p_single_jump(h, d, caps) for h, d in landed_jumps if h >= c["rise_min"]]


def r_j(p_jumps, c):
    """Eq. (15): w_j p_avg [g_s(S(p_j)) + l_j], paid when a jump lands; w_j = 0 if that jump is below `good`.
    g_s is taken as the identity on S in [0, 1] (the paper gives no constants): even jumps pay more."""
    if not p_jumps or p_jumps[-1] < c["good"]:
        return 0.0
    return c["w_j"] * float(np.mean(p_jumps)) * (jump_entropy(p_jumps) + c["l_j"])
