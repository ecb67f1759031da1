name: space_robot
description: >
  A free-floating base with a two-link arm (planar, a satellite with a manipulator); its angular
  momentum stays zero, so the base turns when the joints move: theta' = -(b1(q) u1 + b2(q) u2) / M(q),
  M the total inertia (a + b cos q1 + b cos q2 + c cos(q1 + q2) > 0 for a = 6, b = 2, c = 1). With
  the arm straight (q = 0) the first bracket has no theta component: with no order: in the file, a plan
  from there is raised to order 3, one from elsewhere keeps 2.
parameters: {a: 6, b: 2, c: 1}
state: [theta, q1, q2]
strata:
  - name: floating
    fields:
      joint1: [-(b + cos(q1) + c*cos(q1 + q2)) / (a + b*cos(q1) + b*cos(q2) + c*cos(q1 + q2)), 1, 0]
      joint2: [-(c + cos(q2) + c*cos(q1 + q2)) / (a + b*cos(q1) + b*cos(q2) + c*cos(q1 + q2)), 0, 1]
tasks:
  reorient: {goal: {theta: 0.5}}
  big_turn: {goal: {theta: 3}}
  arm_out: {goal: {q1: 1.5, q2: -1.0, theta: 0.2}}
