"""The engine's arena layout, named once (pure Python: no kernels, no numba).

Shared by the controller step (:mod:`mmctl.sim.controller_kernels`), the fused
simulation step (:mod:`mmctl.sim.kernels`), the plan that allocates the arrays
(:mod:`mmctl.sim.plan`) and the Python views that read them (``StepView``,
:class:`mmctl.sim.io_controller.Controller`). See :mod:`mmctl.sim.kernels` for what
each block holds.
"""
from __future__ import annotations

from ..control import step_kernels as _cs

# ---- the components whose segments the plan places (table at IP[H_TABLE:])
(C_LEADER, C_OBSERVER, C_QPPC, C_SURFACE, C_BASIS, C_LEARNER, C_COMP, C_CTRL, C_FAULTS,
 C_DIST, C_FF, C_ACT, C_DOB) = range(13)
N_COMPONENTS = 13
# ---- IP header
(H_N, H_NJ, H_STEPS, H_LOG_EVERY, H_LI, H_BAD, H_PLANT_EULER, H_ML, H_KW, H_LOGIDX,
 H_KWLOG) = range(11)
H_TABLE = 11
H_SIZE = H_TABLE + 4 * N_COMPONENTS          # then the logged joints' flat indices
# ---- P header: the step and the time the after-Ta metrics start from
P_DT, P_TA = 0, 1
P_HEAD = 2
# ---- rows of X / XD
X_Q, X_DQ, X_OBS, X_CTRL = 0, 1, 2, 5
X_DOB = X_CTRL + _cs.CX_ROWS                  # the disturbance observer's z
X_ROWS = X_DOB + 1
# ---- rows of S
(S_HT, S_TAUC, S_TAUA, S_FF, S_TAUF, S_G, S_IAE, S_ITAE, S_ISV, S_ISVFB, S_REV, S_PTAU,
 S_PDTAU, S_MAXE, S_MAXTRK, S_PEAK, S_PEAKTA, S_SAT, S_TSAT, S_AHAT, S_UEFF, S_TAUU,
 S_SCRATCH) = range(23)
S_ROWS = S_SCRATCH + 4                        # scratch: the leader signal (4 N <= 4 m), then 2 rows
# ---- disturbance segment (mmctl.sim.disturbance.Disturbance): [omega, onset, amp (m), bias (m)]
DS_OMEGA, DS_ONSET, DS_AMP = range(3)
#: the blocks a logged field is read from
BLK_X, BLK_W, BLK_S = 0, 1, 2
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
I_BETA, I_ENV, I_LEADER = range(3)

# return codes
OK, QPPC_DOMAIN, SURFACE_DOMAIN, NON_FINITE, BAD_INPUT = 0, 1, 2, 3, 4
