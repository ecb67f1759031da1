name: fingers
description: >
  Finger gaiting (the paper's conclusion): a disk of radius 1 held in the plane by three fingers
  F1-F3 at contact angles s_i on its rim, reoriented by rolling fingers and regrasping. A finger in
  contact rolls the disk: it turns psi at rate rho and pushes the centre (x, y) tangentially at its
  contact point, while the contact point moves along the rim (s_i' = 1). A finger off the disk only
  slides around it (s_i) and lifts (h_i). At least two fingers hold the disk. Assumptions: kinematic
  rolling without slip, each holding finger's motion adds, the others comply; an invented but
  representative model of regrasping, not a specific hand.
parameters: {rho: 0.5, k: 0.3}
state: [x, y, psi]
legs:
  names: [F1, F2, F3]
  coordinates: [s, h]
  contact: h
  inputs:
    roll:
      stance: {psi: rho, x: "-k*sin(psi + s)", y: "k*cos(psi + s)", s: 1}
      air: {s: 1}
    lift:
      air: {h: 1}
  allowed: {min_down: 2}
order: 2
start: {s_F2: 2*pi/3, s_F3: 4*pi/3}   # the fingers spread around the rim (all at one point the grasp is degenerate)
tasks:
  reorient:
    goal: {psi: 1.0}
    segments: 2
  regrasp_and_shift:
    goal: {x: 0.1, psi: 0.5}
    segments: 2
