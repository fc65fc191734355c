"""Derivative propagation (issue 3): J, C, Jp, body points and their q-derivatives against
independent finite differences of full BVP solves, the paper's FD baseline and SciPy's
adaptive integrator.

Finite-difference steps: the shooting converges to a scaled residual <= 1e-10, which leaves
~1e-12 m of noise in solved poses; central differences with h = 1e-5 keep both that noise
(~1e-7 relative) and the truncation error (~h^2 ~ 1e-10) well below the 1e-6 target for J and
C. For the Hessians, differences of J (which is itself exact for the discrete scheme) with
h = 1e-5 give ~1e-7 relative, below the 1e-5 target.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

import ctrqp
from ctrqp import finite_difference as fd
from ctrqp.bench.accuracy import reference_kinematics
from ctrqp.derivatives import kinematics_at

ROBOT = ctrqp.paper_robot()

# overlapping curved sections (torsional coupling), away from breakpoint coincidences
CASES = {
    "unloaded": ([0.3, 2.0, -1.0], [0.0251, 0.0203, 0.0752], None),
    "force": ([1.0, -0.5, 2.5], [0.0312, 0.0347, 0.0523], [0.05, -0.1, -0.2, 0.0, 0.0, 0.0]),
    "wrench": ([-2.0, 0.7, 1.9], [0.0417, 0.0155, 0.0681], [0.1, 0.05, -0.15, 1e-3, -2e-3, 2e-3]),
}


def rel(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


def twist(g_plus, g_minus, h):
    X = scipy.linalg.logm(g_plus @ np.linalg.inv(g_minus)).real / (2 * h)
    return np.array([X[0, 3], X[1, 3], X[2, 3], X[2, 1], X[0, 2], X[1, 0]])


@pytest.fixture(scope="module", params=list(CASES))
def case(request):
    alpha, gamma, wrench = CASES[request.param]
    q = ROBOT.q_from(alpha, gamma)
    kin = ROBOT.kinematics(q, wrench, hessians=True, points=[0.041, 0.065, 0.093])
    return q, kin


def test_torsion_couples(case):
    """The cases are informative: non-zero torsion and second derivatives."""
    _, kin = case
    assert np.abs(kin.shape.torsion).max() > 0.1
    assert np.abs(kin.dJ).max() > 1.0


def test_jacobian_against_bvp_differences(case):
    q, kin = case
    h = 1e-5
    J = np.zeros((6, ROBOT.dof))
    Jp = np.zeros((3, ROBOT.dof))
    for k in range(ROBOT.dof):
        e = np.zeros(ROBOT.dof)
        e[k] = h
        gp = ROBOT.solve(q + e, kin.shape.wrench, guess=kin.shape).tip
        gm = ROBOT.solve(q - e, kin.shape.wrench, guess=kin.shape).tip
        J[:, k] = twist(gp, gm, h)
        Jp[:, k] = (gp[:3, 3] - gm[:3, 3]) / (2 * h)
    assert rel(kin.J, J) < 1e-6
    assert rel(kin.Jp, Jp) < 1e-6
    # p-dot = v + omega x p ties the position Jacobian to the spatial twist
    p = kin.shape.tip_position
    assert np.allclose(kin.Jp, kin.J[:3] + np.cross(kin.J[3:].T, p).T, atol=1e-12)


def test_compliance_against_wrench_differences(case):
    q, kin = case
    C = np.zeros((6, 6))
    Cp = np.zeros((3, 6))
    for k in range(6):
        h = 1e-4 if k < 3 else 2e-6
        e = np.zeros(6)
        e[k] = h
        gp = ROBOT.solve(q, kin.shape.wrench + e, guess=kin.shape).tip
        gm = ROBOT.solve(q, kin.shape.wrench - e, guess=kin.shape).tip
        C[:, k] = twist(gp, gm, h)
        Cp[:, k] = (gp[:3, 3] - gm[:3, 3]) / (2 * h)
    for k in range(6):  # force and moment columns differ by orders of magnitude
        assert rel(kin.C[:, k], C[:, k]) < 1e-6
        assert rel(kin.Cp[:, k], Cp[:, k]) < 1e-6


def test_body_point_jacobians(case):
    q, kin = case
    h = 1e-5
    for j, s in enumerate(kin.points):
        Jp = np.zeros((3, ROBOT.dof))
        J = np.zeros((6, ROBOT.dof))
        for k in range(ROBOT.dof):
            e = np.zeros(ROBOT.dof)
            e[k] = h
            kp = kinematics_at(ROBOT.solve(q + e, kin.shape.wrench, guess=kin.shape), points=[s])
            km = kinematics_at(ROBOT.solve(q - e, kin.shape.wrench, guess=kin.shape), points=[s])
            Jp[:, k] = (kp.point_positions[0] - km.point_positions[0]) / (2 * h)
            g = [np.eye(4), np.eye(4)]
            for g_, kk in zip(g, (kp, km), strict=True):
                g_[:3, :3], g_[:3, 3] = kk.point_rotations[0], kk.point_positions[0]
            J[:, k] = twist(g[0], g[1], h)
        assert rel(kin.point_Jp[j], Jp) < 1e-6
        assert rel(kin.point_J[j], J) < 1e-6
    # a point at the tip's arc length: a fixed s does not move with beta_1, the tip does
    # (by the tangent R e3); the other columns agree up to the truncation error (the extra
    # breakpoint changes the grid)
    tip = kinematics_at(kin.shape, points=[kin.shape.length])
    others = [k for k in range(ROBOT.dof) if k != 1]
    assert rel(tip.point_Jp[0][:, others], kin.Jp[:, others]) < 1e-6
    tangent = kin.shape.rotations[-1][:, 2]
    assert rel(tip.point_Jp[0][:, 1] + tangent, kin.Jp[:, 1]) < 1e-6


def test_hessians_against_jacobian_differences(case):
    q, kin = case
    h = 1e-5
    dJ = np.zeros_like(kin.dJ)
    dC = np.zeros_like(kin.dC)
    dJp = np.zeros_like(kin.dJp)
    dP = np.zeros_like(kin.point_dJp)
    for k in range(ROBOT.dof):
        e = np.zeros(ROBOT.dof)
        e[k] = h
        kp = ROBOT.kinematics(q + e, kin.shape.wrench, guess=kin.shape, points=kin.points)
        km = ROBOT.kinematics(q - e, kin.shape.wrench, guess=kin.shape, points=kin.points)
        dJ[:, :, k] = (kp.J - km.J) / (2 * h)
        dC[:, :, k] = (kp.C - km.C) / (2 * h)
        dJp[:, :, k] = (kp.Jp - km.Jp) / (2 * h)
        dP[:, :, :, k] = (kp.point_Jp - km.point_Jp) / (2 * h)
    assert rel(kin.dJ, dJ) < 1e-5
    assert rel(kin.dJp, dJp) < 1e-5
    for m in range(6):
        assert rel(kin.dC[:, m], dC[:, m]) < 1e-5
    for j in range(len(kin.points)):
        assert rel(kin.point_dJp[j], dP[j]) < 1e-5
    # d^2 p / dq_i dq_j is symmetric: the differences of Jp are, and dJp matches both halves
    assert rel(dJp, dJp.transpose(0, 2, 1)) < 1e-5
    assert rel(kin.dJp, dJp.transpose(0, 2, 1)) < 1e-5


def test_paper_fd_baseline_matches_with_same_integrator(case):
    """The paper's FD baseline (perturbed first-order IVPs, eqs. hessian_intermedia,
    grad_J_C) and derivative propagation agree when both use the same fixed-step grid."""
    _, kin = case
    J, C, dJ, dC, evals = fd.paper_hessians(kin.shape, h=1e-6)
    assert rel(J, kin.J) < 1e-12
    assert rel(C, kin.C) < 1e-12
    assert rel(dJ, kin.dJ) < 1e-6
    assert rel(dC, kin.dC) < 1e-6
    assert evals > 10 * kin.rhs_evaluations / 2


def test_against_scipy_tight_reference():
    """The whole chain against SciPy DOP853 at rtol 1e-10 (independent integrator): the paper's
    finite differences on DOP853 agree to their own accuracy; the same derivative propagation
    on DOP853 (:func:`ctrqp.bench.accuracy.reference_kinematics`) shows the truncation error
    of the fixed-step scheme, which falls more than 40x per halving of ``max_step`` (sixth
    order; RK4 would give 16x)."""
    alpha, gamma, wrench = CASES["force"]
    q = ROBOT.q_from(alpha, gamma)
    kin = ROBOT.kinematics(q, wrench, hessians=True)
    J, C, dJ, dC, _ = fd.paper_hessians(kin.shape, h=1e-5, integrator="DOP853", rtol=1e-10)
    assert rel(kin.J, J) < 1e-6
    assert rel(kin.C, C) < 1e-6
    assert rel(kin.dJ, dJ) < 1e-5
    assert rel(kin.dC, dC) < 1e-5
    tip, ref = reference_kinematics(kin.shape)
    errors = []
    for step in (0.012, 0.006):
        k = ctrqp.paper_robot(max_step=step).kinematics(q, wrench, hessians=True,
                                                        guess=kin.shape)
        errors.append([np.linalg.norm(k.shape.tip_position - tip), rel(k.J, ref.J),
                       rel(k.C, ref.C), rel(k.dJ, ref.dJ), rel(k.dC, ref.dC)])
    coarse, fine = np.array(errors)
    assert np.all(coarse < [1e-8, 1e-6, 1e-6, 1e-5, 1e-5]), coarse
    assert np.all(coarse / fine > 40.0), coarse / fine


def test_heavily_loaded_configuration_meets_the_accuracy_goals():
    """The configuration with the largest errors of the accuracy study (`ctrqp bench accuracy
    --samples 100 --seed 1`: 0.31 N, straight segments bent by the load), against SciPy
    DOP853 at rtol 1e-10: before the steps shrank with the load it gave J 3.1e-6, C 2.7e-6,
    dJ 2.1e-5 at the default step bound."""
    q = np.array([-1.85059662, -0.23978699, 2.34242047, -0.14341169, 0.00464724, -0.00814403])
    wrench = np.array([-0.08717704, -0.16258292, -0.24426164, -0.00265709, -0.0038374,
                       -0.00493344])
    kin = ROBOT.kinematics(q, wrench, hessians=True)
    tip, ref = reference_kinematics(kin.shape)
    assert np.linalg.norm(kin.shape.tip_position - tip) < 1e-8
    assert rel(kin.J, ref.J) < 1e-6
    assert rel(kin.C, ref.C) < 1e-6
    assert rel(kin.dJ, ref.dJ) < 1e-5
    assert rel(kin.dC, ref.dC) < 1e-5


def test_bvp_reference_functions(case):
    q, kin = case
    J, C, Jp = fd.bvp_jacobians(ROBOT, q, kin.shape.wrench, h=1e-5, guess=kin.shape)
    assert rel(J, kin.J) < 1e-6
    assert rel(Jp, kin.Jp) < 1e-6
    assert rel(C[:, :3], kin.C[:, :3]) < 1e-4  # force columns with the default 1e-5 N step


def test_breakpoints_crossing_as_beta_moves():
    """Moving beta_3 carries the end of tube 3 across tube 1's curvature transition: on each
    side derivatives match differences taken on that side, and at the tie they are finite
    and equal one side's derivative."""
    alpha = [0.4, -1.2, 2.2]
    q0 = ROBOT.q_from(alpha, [0.02, 0.02, 0.08])
    l = ROBOT.lengths
    ls = np.array([t.straight_length for t in ROBOT.tubes])
    q_tie = q0.copy()
    q_tie[5] = q_tie[1] + ls[0] - l[2]  # s_e,3 == s_t,1 exactly in floating point
    assert q_tie[5] + l[2] == q_tie[1] + ls[0]
    kt = ROBOT.kinematics(q_tie, hessians=True)
    assert np.all(np.isfinite(kt.J)) and np.all(np.isfinite(kt.dJ))
    sides = []
    for shift in (-2e-3, 2e-3):
        q = q_tie.copy()
        q[5] += shift
        kin = ROBOT.kinematics(q, hessians=True)
        h = 1e-5
        for k in (1, 5):  # beta_1 and beta_3 move the two breakpoints
            e = np.zeros(ROBOT.dof)
            e[k] = h
            kp = ROBOT.kinematics(q + e, guess=kin.shape)
            km = ROBOT.kinematics(q - e, guess=kin.shape)
            assert rel(kin.Jp[:, k], (kp.shape.tip_position - km.shape.tip_position) / (2 * h)) \
                < 1e-6
            assert rel(kin.dJ[:, :, k], (kp.J - km.J) / (2 * h)) < 1e-5
        sides.append(kin)
    # one-sided derivative at the tie: equals the limit of one of the sides
    one_sided = []
    for sign in (-1.0, 1.0):
        e = np.zeros(ROBOT.dof)
        e[5] = sign * 1e-7
        g = ROBOT.solve(q_tie + e, guess=kt.shape).tip_position
        one_sided.append((g - kt.shape.tip_position) / (sign * 1e-7))
    assert min(rel(kt.Jp[:, 5], d) for d in one_sided) < 1e-4


def test_points_validation(case):
    _, kin = case
    with pytest.raises(ctrqp.ConfigurationError):
        kinematics_at(kin.shape, points=[-0.01])
    with pytest.raises(ctrqp.ConfigurationError):
        kinematics_at(kin.shape, points=[kin.shape.length + 1e-3])
    with pytest.raises(ctrqp.ConfigurationError):
        kinematics_at(kin.shape, points=[np.nan])


def test_first_order_only_has_no_hessians(case):
    q, kin = case
    k1 = ROBOT.kinematics(q, kin.shape.wrench, guess=kin.shape)
    assert k1.dJ is None and not k1.hessians
    assert np.allclose(k1.J, kin.J, rtol=0, atol=1e-12 * np.abs(kin.J).max())
    assert np.allclose(k1.C, kin.C, rtol=1e-12, atol=0)


def test_jacobian_only_hessians_equal_the_full_set(case):
    _, kin = case
    kj = kinematics_at(kin.shape, hessians="J", points=kin.points)
    assert kj.dC is None and kj.dCp is None and kj.hessians
    assert kj.covers("J") and kj.covers(False) and not kj.covers(True)
    assert kin.covers(True) and kin.covers("J")
    for name in ("dJ", "dJp", "point_dJ", "point_dJp", "J", "C", "point_J"):
        ref = getattr(kin, name)
        assert np.allclose(getattr(kj, name), ref, rtol=0, atol=1e-12 * np.abs(ref).max()), name
    assert kj.rhs_evaluations == kin.rhs_evaluations  # the same grids, fewer directions
    with pytest.raises(ctrqp.ConfigurationError, match="hessians must be"):
        kinematics_at(kin.shape, hessians="C")
    with pytest.raises(ctrqp.ConfigurationError, match="hessians must be"):  # before the solve
        kin.shape.robot.kinematics(np.full(6, np.nan), hessians="C")


def test_configuration_and_stacks_ask_for_the_hessians_they_need(robot):
    from ctrqp import tasks

    cfg = ctrqp.Configuration(robot, robot.q_from([0.3, 2.0, -1.0], [0.0251, 0.0203, 0.0752]))
    vmi, cmi = tasks.Manipulability("vmi"), tasks.Manipulability("cmi")
    assert tasks.hessians_needed([tasks.JointLimits(robot)]) is False
    assert tasks.hessians_needed([vmi]) == "J" and tasks.hessians_needed([vmi, cmi]) is True
    kj = tasks.stack_kinematics(cfg, [vmi])
    assert kj.dJ is not None and kj.dC is None and vmi.objective(kj) is not None
    with pytest.raises(ctrqp.ConfigurationError, match="Hessians of C"):
        cmi.objective(kj)
    assert cfg.kinematics(hessians="J") is kj  # cached
    full = tasks.stack_kinematics(cfg, [vmi, cmi])
    assert full is not kj and full.dC is not None and cmi.objective(full) is not None
    assert cfg.kinematics(hessians="J") is full  # the full set covers "J"
