name: quadruped
description: >
  A kinematic quadruped crawling with at least three feet down, described by a leg template.
  Each leg L (LF, RF, LH, RH) has a swing angle phi_L and a foot height h_L (contact L: h_L = 0).
  While a leg stands, its swing pushes the body along the heading at half speed and yaws it by
  side_L * l / 2 (left legs one way, right legs the other: skid steering); in the air it only moves
  phi_L, and lift_L raises the foot. Assumptions: quasi-static, point feet without slip, each stance
  leg's contribution adds (as in the paper's hexapod), body frame at the centre.
parameters: {l: 0.4}
state: [x, y, theta]
legs:
  names: [LF, RF, LH, RH]
  parameters: {side: [1, -1, 1, -1]}
  coordinates: [phi, h]
  contact: h
  inputs:
    swing:
      stance: {x: cos(theta)/2, y: sin(theta)/2, theta: side*l/2, phi: 1}
      air: {phi: 1}
    lift:
      air: {h: 1}
  allowed: {min_down: 3}
order: 2
tasks:
  forward: {goal: {x: 1}, segments: 2}
  turn: {goal: {x: 0.5, y: 0.3, theta: 0.6}, segments: 2}
  sidestep: {goal: {y: 0.4}, segments: 4}
