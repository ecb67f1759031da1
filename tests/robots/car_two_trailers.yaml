# A car towing two trailers, each hitched at the axle of the one before (Laumond; Sordalen): growth
# vector (2, 3, 4, 5, 6), so order 5 spans. At the start every bracket of degree 5 has an x component,
# and fictitious inputs of minimum norm over all the fields drove it forward by brackets (a third of
# the way by the drive, two thirds by two degree-5 brackets): `forward` ran out of moves, `reverse`
# took 43,395. Graded inputs drive it by one move (tests/test_planning_extended.py). Other goals
# (theta2 = 0.2, a sideways step of 0.05) ended "at this pace": a pass's error shrinks like its step
# to the power 1.2 at order 5. Since stop 37 a pass that lands off is corrected by Newton's method on
# its moves' amplitudes, and those two converge (tests/test_planning_shooting.py). y = 0.5 did not
# until stop 38, when the gate for that correction widened after a corrected pass (docs/method.md,
# rule 2b): 4,710 moves in about 9 s.
name: car_two_trailers
parameters: {L: 1, d1: 1, d2: 1}
state: [x, y, theta, phi, theta1, theta2]
order: 5
limits: {phi: [-1.2, 1.2]}
strata:
  - name: smooth
    fields:
      drive: [cos(theta), sin(theta), tan(phi)/L, 0, sin(theta - theta1)/d1, cos(theta - theta1)*sin(theta1 - theta2)/d2]
      steer: [0, 0, 0, 1, 0, 0]
tasks:
  forward: {goal: {x: 1}}
  reverse: {goal: {x: -1}}
