"""The engine's arena layout, named once (pure Python: no kernels, no numba).

Shared by the controller step (:mod:`mmctl.sim.controller_kernels`), the fused
simulation step (:mod:`mmctl.sim.kernels`), the plan that allocates the arrays
(:mod:`mmctl.sim.plan`) and the Python views that read them (``StepView``,
:class:`mmctl.sim.io_controller.Controller`). See :mod:`mmctl.sim.kernels` for what
each block holds.
"""
from __future__ import annotations

from .._kdata import Layout
from ..control import step_kernels as _cs

# ---- the components whose segments the plan places (table at IP[H_TABLE:])
COMPONENTS = Layout("components", ("leader", "observer", "qppc", "surface", "basis", "learner",
                                   "comp", "ctrl", "faults", "dist", "ff", "act", "dob"))
(C_LEADER, C_OBSERVER, C_QPPC, C_SURFACE, C_BASIS, C_LEARNER, C_COMP, C_CTRL, C_FAULTS,
 C_DIST, C_FF, C_ACT, C_DOB) = COMPONENTS("leader", "observer", "qppc", "surface", "basis",
                                          "learner", "comp", "ctrl", "faults", "dist", "ff",
                                          "act", "dob")
N_COMPONENTS = COMPONENTS.size
# ---- IP header, then the table (4 ints per component: float offset and size, int
#      offset and size), then the logged joints' flat indices
HEADER = Layout("IP header", ("n", "nj", "steps", "log_every", "li", "bad", "plant_euler",
                              "ml", "kw", "logidx", "kwlog", ("table", 4 * N_COMPONENTS)))
(H_N, H_NJ, H_STEPS, H_LOG_EVERY, H_LI, H_BAD, H_PLANT_EULER, H_ML, H_KW, H_LOGIDX,
 H_KWLOG, H_TABLE) = HEADER("n", "nj", "steps", "log_every", "li", "bad", "plant_euler", "ml",
                            "kw", "logidx", "kwlog", "table")
H_SIZE = HEADER.size
# ---- P header: the step and the time the after-Ta metrics start from
P_HEADER = Layout("P header", ("dt", "Ta"))
P_DT, P_TA = P_HEADER("dt", "Ta")
P_HEAD = P_HEADER.size
# ---- rows of X / XD: the plant, the observer (q̂, v, h), the controller's rows, the
#      disturbance observer's z
XROWS = Layout("X rows", ("q", "dq", ("obs", 3), ("ctrl", _cs.CX_ROWS), "dob"))
X_Q, X_DQ, X_OBS, X_CTRL, X_DOB = XROWS("q", "dq", "obs", "ctrl", "dob")
X_ROWS = XROWS.size
# ---- rows of S; scratch: the leader signal (4 N <= 4 m), then 2 rows
SROWS = Layout("S rows", (
    "Ht", "tau_cmd", "tau_applied", "ff", "tau_free", "G", "iae", "itae", "isv", "isv_fb",
    "rev", "ptau", "pdtau", "max_e", "max_trk", "peak", "peak_ta", "sat", "t_sat", "ahat",
    "u_eff", "tau_unlimited", ("scratch", 4)))
(S_HT, S_TAUC, S_TAUA, S_FF, S_TAUF, S_G, S_IAE, S_ITAE, S_ISV, S_ISVFB, S_REV, S_PTAU,
 S_PDTAU, S_MAXE, S_MAXTRK, S_PEAK, S_PEAKTA, S_SAT, S_TSAT, S_AHAT, S_UEFF, S_TAUU,
 S_SCRATCH) = SROWS("Ht", "tau_cmd", "tau_applied", "ff", "tau_free", "G", "iae", "itae",
                    "isv", "isv_fb", "rev", "ptau", "pdtau", "max_e", "max_trk", "peak",
                    "peak_ta", "sat", "t_sat", "ahat", "u_eff", "tau_unlimited", "scratch")
S_ROWS = SROWS.size
# ---- disturbance segment (mmctl.sim.disturbance.Disturbance): [omega, onset, amp (m), bias (m)]
DS_OMEGA, DS_ONSET, DS_AMP = Layout("disturbance float", ("omega", "onset", "amp"))(
    "omega", "onset", "amp")
#: the blocks a logged field is read from
BLK_X, BLK_W, BLK_S = Layout("log blocks", ("X", "W", "S"))("X", "W", "S")
#: the logged per-joint fields, in the results order: (name, block, row)
LOG_FIELDS = (("q", BLK_X, X_Q), ("dq", BLK_X, X_DQ), ("qhat", BLK_X, X_OBS),
              ("v", BLK_X, X_OBS + 1), ("h", BLK_X, X_OBS + 2), ("E", BLK_W, _cs.CW_E),
              ("e", BLK_W, _cs.CW_E_VEL), ("sigma", BLK_W, _cs.CW_SIGMA),
              ("tau_h", BLK_W, _cs.CW_TAUH), ("tau_cmd", BLK_S, S_TAUC),
              ("tau_applied", BLK_S, S_TAUA), ("gamma1", BLK_X, X_CTRL + _cs.CX_G1),
              ("gamma2", BLK_X, X_CTRL + _cs.CX_G2))
LOG_KEYS_NN = tuple(f[0] for f in LOG_FIELDS)
LOG_BLOCK = tuple(f[1] for f in LOG_FIELDS)          # read by the kernel, by position
LOG_ROW = tuple(f[2] for f in LOG_FIELDS)
N_LOGGED = len(LOG_FIELDS)
# ---- the controller step's info vector (mmctl.sim.controller_kernels.controller_update):
#      [beta, envelope, leader (4 N: q_L, v_0, h_0, h_0 dot)]
I_BETA, I_ENV, I_LEADER = Layout("controller info", ("beta", "envelope", "leader"))(
    "beta", "envelope", "leader")

# return codes
CODES = Layout("step codes", ("ok", "qppc_domain", "surface_domain", "non_finite",
                              "bad_input"))
OK, QPPC_DOMAIN, SURFACE_DOMAIN, NON_FINITE, BAD_INPUT = CODES(
    "ok", "qppc_domain", "surface_domain", "non_finite", "bad_input")
