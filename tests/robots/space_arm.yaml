# A free-floating planar robot: a base with a two-link arm, no external forces, zero angular momentum
# (Nakamura and Mukherjee, IEEE Trans. Robotics and Automation 1991, simplified). The joint rates are
# the inputs; the base turns the other way by a ratio of inertias that depends on the elbow angle q2.
# Its fields are rational in cos(q2), so their brackets grow about 4 times a degree in expression
# nodes: the robot on which a plan of --order 8 spent minutes in one sympy call (stop 34).
name: space_arm
state: [theta, q1, q2]
parameters: {a: 3, b: 1, c: 4, e: 1}
order: 3
strata:
  - name: free
    fields:
      joint1: [-(a + b*cos(q2))/(c + 2*b*cos(q2)), 1, 0]
      joint2: [-(e + b*cos(q2))/(c + 2*b*cos(q2)), 0, 1]
tasks:
  turn: {goal: {theta: 1}}
  turn_and_pose: {goal: {theta: -2, q1: 1, q2: 0.5}}
