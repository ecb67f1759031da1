name: unicycle
description: >
  The kinematic unicycle (a wheel rolling without slipping): drive u1 along the heading, turn u2.
  One stratum, no contacts: a smooth nonholonomic system that is not nilpotent, so one pass of the
  order-2 planner is approximate and the iteration from the reached state converges (METHOD-NOTES).
state: [x, y, theta]
order: 2
strata:
  - name: smooth
    contacts: []
    fields:
      drive: [cos(theta), sin(theta), 0]
      turn: [0, 0, 1]
tasks:
  parallel_park:
    description: sideways by one (0,0,0) -> (0,1,0), the classic parallel parking
    goal: {y: 1}
  diagonal:
    goal: {x: 1, y: 1, theta: 1}
  sideways_far:
    description: sideways by 10; too far for one segment, so tracked in 20
    goal: {y: 10}
    segments: 20
