name: car_trailer
description: >
  A car towing one trailer (kinematic, rolling without slipping): rear-axle position (x, y), heading
  theta, steering angle phi, trailer heading theta1; wheelbase L, hitch-to-axle distance d (hitched at
  the car's rear axle). x' = cos(theta) u1, y' = sin(theta) u1, theta' = tan(phi)/L u1,
  theta1' = sin(theta - theta1)/d u1, phi' = u2. Growth vector (2, 3, 4, 5): the sideways direction
  needs brackets of degree 3 and 4, so order 4. Not nilpotent, and the trailer's rate is no cascade
  (theta1 drives itself), so the replay solves it by collocation. The steering is limited to
  |phi| <= 1.2 rad, away from the pole of tan at pi/2. (Laumond, Robot Motion Planning and Control,
  1998; Murray and Sastry, IEEE TAC 1993, who put it in chained form.)
parameters: {L: 1, d: 1}
state: [x, y, theta, phi, theta1]
order: 4
limits: {phi: [-1.2, 1.2]}
strata:
  - name: smooth
    fields:
      drive: [cos(theta), sin(theta), tan(phi)/L, 0, sin(theta - theta1)/d]
      steer: [0, 0, 0, 1, 0]
tasks:
  sideways: {goal: {y: 0.5}, description: "the issue's task: half a unit sideways, headings back to 0"}
  far_sideways: {goal: {y: 2}}
  turn_round: {goal: {theta: pi, theta1: pi}, description: "car and trailer end facing backwards"}
