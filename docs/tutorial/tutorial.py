# ruff: noqa: E402  (each step imports what it introduces, for the tutorial page)
"""The tutorial's code: docs/tutorial.rst shows it step by step, tests/test_docs.py runs it.

    python docs/tutorial/tutorial.py
"""

# [robot]
import numpy as np

import ctrqp

robot = ctrqp.paper_robot()          # the paper's three NiTi tubes (Table 2)
q0 = robot.q_from(alpha=np.deg2rad([72.0, -156.0, -157.0]),  # base rotations
                  gamma=[0.110, 0.073, 0.042])                # exposed lengths (m)
wrench = [0.0, 0.0, -0.05, 0.0, 0.0, 0.0]  # tip [F (N), L (N m)], world frame
cfg = ctrqp.Configuration(robot, q0, wrench)  # solves the shape once
print("tip at", np.round(cfg.tip * 1e3, 2), "mm")
# [/robot]

# [kinematics]
kin = cfg.kinematics(hessians=True)  # derivative propagation, cached on cfg
print("J", kin.J.shape, "C", kin.C.shape, "dJp/dq", kin.dJp.shape)

from ctrqp import manipulability as mu

vmi = mu.vmi(kin.Jp, kin.dJp)        # the value and its gradient in q
print(f"tip VMI {vmi.value:.3e}, |gradient| {np.linalg.norm(vmi.gradient):.3e}")
# [/kinematics]

# [trajectory]
from ctrqp.scene import Sphere, Trajectory

start = cfg.tip
end = start + np.array([0.0, -0.012, 0.0])
line = Trajectory.line(start, end, points=12)  # 1 mm per step
center = start + np.array([0.004, -0.006, 0.0])
obstacle = Sphere(center=center, radius=0.002)  # 2 mm beside the path
# [/trajectory]

# [stack]
from ctrqp.tasks import (
    ElasticStability,
    JointLimits,
    Manipulability,
    ObstacleAvoidance,
    TipPosition,
    VelocityLimits,
)

tip = TipPosition(gain=1.0)   # the primary task: follow the line
stack = [
    tip,
    JointLimits(robot),       # the joint-limit weight W(q)
    VelocityLimits(rotation=1.0, translation=0.01),  # rad/s, m/s
    ObstacleAvoidance(obstacle, threshold=0.003, speed=0.002),
    Manipulability("vmi", weighted=True, gain=20.0, adaptive=2.0),
]
# [/stack]

# [solve]
from ctrqp.solvers import DLS, QP, RR, TSGP

dt = 0.5
tip.set_target(line.points[0])
for solver in (TSGP(), RR(), DLS(), QP()):
    out = solver.solve(cfg, stack, dt)
    print(f"{out.solver:8s} q-dot {np.round(out.qdot, 4)}, {len(out.active)} active")
# [/solve]

# [loop]
solver = TSGP()
state = cfg
errors = []
for target in line.points:
    tip.set_target(target)                 # re-target the tracking task
    out = solver.solve(state, stack, dt)   # q-dot from the stack at this state
    state = state.integrate(out.qdot, dt)  # next state, same equilibrium branch
    errors.append(np.linalg.norm(state.tip - target))
print("by hand: errors (mm)", np.round(np.array(errors) * 1e3, 3))
# [/loop]

# [control_step]
from ctrqp.control import control_step, retarget

state = cfg
for target in line.points:
    retarget(stack, target)        # every task that follows the trajectory
    step = control_step(state, stack, solver, dt)  # + guard and step checks
    state = step.configuration
error = np.linalg.norm(state.tip - line.points[-1])
print(f"control_step: final error {error * 1e3:.3f} mm")
# [/control_step]

# [simulate]
from ctrqp.control import simulate

result = simulate(robot, q0, line, [*stack, ElasticStability(minimum=0.05)],
                  TSGP(), dt=dt, wrench=wrench, obstacles=[obstacle])
print(f"simulate: {len(result.q)} of {result.steps_planned} steps, "
      f"max error {result.position_error.max() * 1e3:.3f} mm, "
      f"min clearance {result.obstacle_distance.min() * 1e3:.2f} mm")
# [/simulate]
