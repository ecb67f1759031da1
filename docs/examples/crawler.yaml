# A legged crawler whose stance pushes the body along the leg's angle (docs/tutorial.md, section 8):
# not nilpotent, with joint ranges |phi| <= 0.6 and foot heights in [0, 0.3] as limits.
# Measured at stop 41: `far` (x = 5, y = 2) converged in 1,380 moves (2.5 s of the command).
name: crawler
parameters: {l: 0.4}
state: [x, y, theta]
legs:
  names: [LF, RF, LH, RH]
  parameters: {side: [1, -1, 1, -1]}
  coordinates: [phi, h]
  contact: h
  inputs:
    swing:
      stance: {x: cos(theta + phi)/2, y: sin(theta + phi)/2, theta: side*l*cos(phi)/2, phi: 1}
      air: {phi: 1}
    lift:
      air: {h: 1}
  allowed: {min_down: 3}
order: 2
limits: {phi_LF: [-0.6, 0.6], phi_RF: [-0.6, 0.6], phi_LH: [-0.6, 0.6], phi_RH: [-0.6, 0.6], h_LF: [0, 0.3], h_RF: [0, 0.3], h_LH: [0, 0.3], h_RH: [0, 0.3]}
tasks:
  forward: {goal: {x: 1}}
  sidestep: {goal: {y: 0.4}}
  turn: {goal: {theta: 0.6}}
  far: {goal: {x: 5, y: 2}}
