"""mmctl.models.batch.ArmBatch against the combined-model Formation (the oracle), issue 10.

Formation appends every arm to one Pinocchio model and runs the serial algorithms
(CRBA, computeMinverse, ABA, RNEA, generalized gravity) on it; ArmBatch never builds
that model and runs Pinocchio's parallel ABA / RNEA per model group. Agreement at
random states on formations exercising each gravity path (off, one shared base-frame
gravity per group, per-arm gravities from rotated bases) is the test.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from mmctl.errors import ParameterError
from mmctl.models import Formation, load_arm
from mmctl.models.batch import MIN_PARALLEL_BATCH, ArmBatch

TOL = 1e-10
TABLE2 = [f"R-{k}" for k in range(1, 8)]


def rel(a, b) -> float:
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    return float(np.abs(a - b).max() / max(1.0, np.abs(b).max()))


def rotations(n: int, seed: int) -> list[pin.SE3]:
    rng = np.random.default_rng(seed)
    return [pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3)) for _ in range(n)]


def _case(name):
    """(arms, base_poses, gravity, world_gravity) of the named formation."""
    if name == "table2-paper":
        return [load_arm(a) for a in TABLE2], None, "paper", None
    if name == "table2-physical-rotated":
        arms = [load_arm(a) for a in TABLE2]
        return arms, rotations(len(arms), 3), "physical", None
    if name == "mixed2-none":          # different 2-joint robots, interleaved, repeated
        arms = [load_arm(a) for a in ("R-1", "double_pendulum", "R-5", "asr_twodof")]
        return arms + arms[::-1], None, "none", None
    if name == "ur5-physical-rotated":
        return [load_arm("ur5") for _ in range(3)], rotations(3, 1), "physical", None
    if name == "ur-mixed-physical":    # one UR5 group with shared gravity, others rotated
        ur5 = load_arm("ur5")
        arms = [ur5, load_arm("ur3"), ur5, load_arm("ur10"), load_arm("ur3")]
        poses = [pin.SE3.Identity(), *rotations(1, 5), pin.SE3.Identity(), *rotations(2, 6)]
        return arms, poses, "physical", (0.0, 0.0, -9.81)
    raise AssertionError(name)


CASES = ["table2-paper", "table2-physical-rotated", "mixed2-none", "ur5-physical-rotated",
         "ur-mixed-physical"]


@pytest.fixture(scope="module", params=CASES)
def pair(request):
    arms, poses, gravity, wg = _case(request.param)
    F = Formation(arms, poses, gravity=gravity, world_gravity=wg)
    B = ArmBatch(arms, poses, gravity=gravity, world_gravity=wg)
    F.case = (arms, poses, gravity, wg)
    return F, B


def states(B, seed):
    rng = np.random.default_rng(seed)
    shape = (B.n, B.dof)
    return (rng.uniform(-3, 3, shape), rng.uniform(-3, 3, shape), rng.uniform(-20, 20, shape),
            rng.uniform(-5, 5, shape))


@pytest.mark.parametrize("seed", [0, 1])
def test_every_method_matches_the_combined_model(pair, seed):
    F, B = pair
    q, dq, tau, x = states(B, seed)
    assert rel(B.mass_matrix(q), F.mass_matrix(q)) < TOL
    assert rel(B.inverse_mass(q), F.inverse_mass(q)) < TOL
    for part, oracle in zip(B.split_inverse_mass(q), F.split_inverse_mass(q)):
        assert rel(part, oracle) < TOL
    assert rel(B.gravity(q), F.gravity(q)) < TOL
    assert rel(B.nonlinear_effects(q, dq), F.nonlinear_effects(q, dq)) < TOL
    assert rel(B.forward_dynamics(q, dq, tau), F.forward_dynamics(q, dq, tau)) < TOL
    assert rel(B.forward_dynamics(q, dq, tau, x), F.forward_dynamics(q, dq, tau, x)) < TOL
    # inverse dynamics: M ddq + C dq + G from the oracle's CRBA and nonlinear effects
    tau_id = np.einsum("nij,nj->ni", F.mass_matrix(q), x) + F.nonlinear_effects(q, dq)
    assert rel(B.inverse_dynamics(q, dq, x), tau_id) < TOL
    # and RNEA inverts ABA
    assert rel(B.inverse_dynamics(q, dq, B.forward_dynamics(q, dq, tau)), tau) < TOL


@pytest.mark.parametrize("method,seed", [("aba", 2), ("aba", 3), ("rnea_inv", 4),
                                         ("rnea", 5)])
def test_aba_minv_matches_formation_step_and_is_affine(pair, method, seed):
    F, B = pair
    if method != B.minv_method:
        arms, poses, gravity, wg = F.case
        B = ArmBatch(arms, poses, gravity=gravity, world_gravity=wg, minv_method=method)
    q, dq, tau, u = states(B, seed)
    tau_free = tau - F.paper_gravity if F.gravity_mode == "paper" else tau
    flat = [np.ascontiguousarray(a).reshape(-1) for a in (q, dq, tau_free)]
    ddq, Minv = B.aba_minv(*flat)
    ddq_F, Minv_F = F.aba_minv(*flat)
    assert ddq.shape == (B.n * B.dof,) and Minv.shape == (B.n, B.dof, B.dof)
    assert rel(ddq, ddq_F) < TOL
    N = B.dof
    blocks = np.stack([Minv_F[i * N:(i + 1) * N, i * N:(i + 1) * N] for i in range(B.n)])
    # computeMinverse only guarantees the upper triangle: compare it, and our symmetry
    iu = np.triu_indices(N)
    assert rel(Minv[:, iu[0], iu[1]], blocks[:, iu[0], iu[1]]) < TOL
    assert rel(Minv, F.inverse_mass(q)) < TOL
    # ABA is affine in tau: ddq_free + Minv u = forward dynamics at tau_free + u
    stepped = ddq.reshape(B.n, N) + np.einsum("nij,nj->ni", Minv, u)
    assert rel(stepped, F.forward_dynamics(q, dq, tau + u)) < TOL
    assert rel(stepped, B.forward_dynamics(q, dq, tau + u)) < TOL


@pytest.mark.parametrize("method", ["aba", "rnea"])
def test_minv_flat_and_aba_flat_are_the_halves_of_aba_minv(pair, method):
    """The engine's two calls under [sensors] (M⁻¹ at the measured q, ABA at the true
    state): each equals its half of the fused ``aba_minv`` (bit for bit on the batched
    backend's ABA columns), at two different states."""
    F, B = pair
    if method != B.minv_method:
        arms, poses, gravity, wg = F.case
        B = ArmBatch(arms, poses, gravity=gravity, world_gravity=wg, minv_method=method)
    q, dq, tau, _ = states(B, 11)
    qm = states(B, 12)[0]
    flat = [np.ascontiguousarray(a).reshape(-1) for a in (q, dq, tau, qm)]
    ddq_ref = B.aba_minv(flat[0], flat[1], flat[2])[0].copy()
    Minv_ref = B.aba_minv(flat[3], flat[1], flat[2])[1].copy()
    Minv = B.minv_flat(flat[3])
    ddq = B.aba_flat(flat[0], flat[1], flat[2])
    if method == "aba":
        assert np.array_equal(Minv, Minv_ref)
    assert rel(Minv, Minv_ref) < TOL
    assert rel(ddq, ddq_ref) < TOL and rel(ddq, F.forward_dynamics(q, dq, tau + (
        F.paper_gravity if F.gravity_mode == "paper" else 0.0)).reshape(-1)) < TOL
    N = F.dof
    iu = np.triu_indices(N)
    Fm = F.minv_flat(flat[3])
    blocks = np.stack([Fm[i * N:(i + 1) * N, i * N:(i + 1) * N] for i in range(F.n)])
    assert rel(blocks[:, iu[0], iu[1]], F.inverse_mass(qm)[:, iu[0], iu[1]]) < TOL
    assert rel(F.aba_flat(flat[0], flat[1], flat[2]), F.aba_minv(*flat[:3])[0]) < TOL
    with pytest.raises(ParameterError, match="minv_flat: q must have"):
        B.minv_flat(flat[3][:-1])


def test_mass_matrix_times_inverse_is_identity(pair):
    _, B = pair
    q = states(B, 7)[0]
    eye = np.broadcast_to(np.eye(B.dof), (B.n, B.dof, B.dof))
    assert rel(B.mass_matrix(q) @ B.inverse_mass(q), eye) < TOL


def test_groups_by_equal_model_and_gravity_paths():
    r1a, r1b, r2 = load_arm("R-1"), load_arm("R-1"), load_arm("R-2")
    B = ArmBatch([r1a, r2, r1b, r2, r1a], gravity="paper")
    assert [g.idx.tolist() for g in B.groups] == [[0, 2, 4], [1, 3]]
    assert B.n == 5 and B.dof == 2 and len(B.arms) == 5 and len(B.base_poses) == 5
    ur5 = load_arm("ur5")
    rot = rotations(2, 9)
    P = ArmBatch([ur5, ur5, ur5], [rot[0], rot[0], rot[1]], gravity="physical")
    assert [g.kind for g in P.groups] == ["basis"]
    S = ArmBatch([ur5, ur5], [rot[0], rot[0]], gravity="physical")
    assert [g.kind for g in S.groups] == ["shared"]


@pytest.mark.parametrize("method", ["aba", "rnea_inv", "rnea"])
def test_two_threads_and_minv_methods_match(method):
    """A batch large enough for 2 threads, interleaved groups; both M^-1 methods."""
    kinds = [load_arm(a) for a in ("R-3", "R-6")]
    n = MIN_PARALLEL_BATCH + 3               # each group > MIN_PARALLEL_BATCH columns
    arms = [kinds[i % 2] for i in range(n)]
    F = Formation(arms, gravity="paper")
    B = ArmBatch(arms, gravity="paper", threads=2, minv_method=method)
    q, dq, tau, u = states(B, 11)
    flat = [np.ascontiguousarray(a).reshape(-1) for a in (q, dq, tau - F.paper_gravity)]
    ddq, Minv = B.aba_minv(*flat)
    assert rel(ddq, F.aba_minv(*flat)[0]) < TOL
    assert rel(Minv, F.inverse_mass(q)) < TOL
    assert rel(B.inverse_mass(q), F.inverse_mass(q)) < TOL
    assert rel(B.forward_dynamics(q, dq, tau, u), F.forward_dynamics(q, dq, tau, u)) < TOL
    # the step buffers are reused: a second call at another state is still right
    q2 = -q
    ddq2, Minv2 = B.aba_minv(np.ascontiguousarray(q2).reshape(-1), *flat[1:])
    assert rel(Minv2, F.inverse_mass(q2)) < TOL


# ---------------------------------------------------------------------- bad input
def _one_line_error(fn, *match):
    with pytest.raises(ParameterError) as exc:
        fn()
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("ArmBatch")
    for m in match:
        assert m in msg, msg
    return msg


def test_bad_input_is_one_line_parameter_error():
    r1, ur5 = load_arm("R-1"), load_arm("ur5")
    _one_line_error(lambda: ArmBatch([]), "arms", "[]")
    _one_line_error(lambda: ArmBatch([r1, "R-2"]), "arm 2", "str")
    _one_line_error(lambda: ArmBatch([r1, r1, ur5], gravity="none"), "arm 3", "'ur5'", "6")
    for bad in (0, -1, 1.5, True, "2"):
        _one_line_error(lambda bad=bad: ArmBatch([r1], threads=bad), "threads", repr(bad))
    _one_line_error(lambda: ArmBatch([r1], gravity="moon"), "gravity", "'moon'")
    _one_line_error(lambda: ArmBatch([r1], minv_method="lu"), "minv_method", "'lu'")
    _one_line_error(lambda: ArmBatch([r1, r1], [pin.SE3.Identity()]), "base_poses", "(2)")
    _one_line_error(lambda: ArmBatch([r1], paper_gravity=(1, 2, 3)), "paper_gravity")
    _one_line_error(lambda: ArmBatch([r1], gravity="physical", world_gravity=(0, 1)),
                    "world_gravity")
    _one_line_error(lambda: ArmBatch([r1, load_arm("R-2")],
                                     gravity="physical", world_gravity=[np.nan, 0, 0]),
                    "world_gravity")
    shear = np.eye(4)
    shear[0, 1] = 0.5
    _one_line_error(lambda: ArmBatch([r1, r1], [np.eye(4), shear]), "base_poses[1]", "arm 2",
                    "rigid")
    _one_line_error(lambda: ArmBatch([r1, r1], [np.eye(4), np.eye(3)]), "arm 2", "(3, 3)")
    _one_line_error(lambda: ArmBatch([r1, load_arm("double_pendulum")], gravity="physical"),
                    "arm 2", "default_gravity", "world_gravity=")
    B = ArmBatch([r1, r1])
    z = np.zeros((2, 2))
    _one_line_error(lambda: B.mass_matrix(np.zeros(4)), "q", "(2, 2)", "(4,)")
    _one_line_error(lambda: B.inverse_mass(np.zeros((2, 3))), "q")
    _one_line_error(lambda: B.gravity(np.zeros((3, 2))), "q")
    _one_line_error(lambda: B.nonlinear_effects(z, np.zeros(2)), "dq")
    _one_line_error(lambda: B.inverse_dynamics(z, z, np.zeros((2, 1))), "ddq")
    _one_line_error(lambda: B.forward_dynamics(z, z, z, np.zeros(3)), "tau_ext")
    _one_line_error(lambda: B.aba_minv(np.zeros(4), np.zeros(4), np.zeros(3)),
                    "aba_minv", "4", "3")


def _held_bytes(B) -> int:
    """Bytes of every numpy array an ArmBatch and its groups hold (views counted once)."""
    seen, total = set(), 0
    for obj in [B, *B.groups]:
        for v in vars(obj).values():
            if isinstance(v, np.ndarray):
                base = v if v.base is None else v.base
                if id(base) not in seen:
                    seen.add(id(base))
                    total += base.nbytes
    return total


def test_memory_is_linear_in_arms():
    """No (nN x nN) array: the held buffers double, not quadruple, when n doubles."""
    kinds = [load_arm(a) for a in TABLE2]
    sizes = [_held_bytes(ArmBatch([kinds[i % 7] for i in range(n)])) for n in (140, 280)]
    assert 1.9 < sizes[1] / sizes[0] < 2.1
    assert sizes[1] < 280 * 2 * 8 * 200           # a few hundred floats per arm
