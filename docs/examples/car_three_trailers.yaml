# A unicycle towing three trailers, each hitched at the axle of the one before (docs/tutorial.md,
# section 8). Six states, growth (2, 3, 4, 5, 6): the sideways direction needs brackets of degree 5.
# Measured at stop 41: `sideways` converged in 12,144 moves (about 16 s): its order-5 passes land 10 to
# 30 times their step from their targets at every step tried, so each is corrected by its moves.
name: car_three_trailers
parameters: {d: 1}
state: [x, y, theta0, theta1, theta2, theta3]
order: 5
strata:
  - name: smooth
    fields:
      drive: [cos(theta0), sin(theta0), 0, sin(theta0 - theta1)/d, cos(theta0 - theta1)*sin(theta1 - theta2)/d, cos(theta0 - theta1)*cos(theta1 - theta2)*sin(theta2 - theta3)/d]
      turn: [0, 0, 1, 0, 0, 0]
tasks:
  sideways: {goal: {y: 0.3}}
  rotate_last: {goal: {theta3: 0.2}}
