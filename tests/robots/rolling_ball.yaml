# A unit ball rolling on a plane without spinning about the vertical (the plate-ball system), written
# the way a new user would: its orientation in ZYX Euler angles, which are singular at beta = +-pi/2
# (tan and 1/cos have poles there; the ball itself is not singular). Growth (2, 3, 5): order 3.
# w1, w2: the ball's angular velocity about the world's x and y axes; x' = w2, y' = -w1.
# (stop 41) A goal whose straight path keeps beta at 0 planned for its whole 30 s and kept nothing:
# an aim correction led a path across the pole and DOP853 crawled there for the P. Hall coordinates.
name: rolling_ball
state: [x, y, alpha, beta, gamma]
order: 3
strata:
  - name: rolling
    fields:
      w1: [0, -1, tan(beta)*cos(alpha), -sin(alpha), cos(alpha)/cos(beta)]
      w2: [1, 0, tan(beta)*sin(alpha), cos(alpha), sin(alpha)/cos(beta)]
tasks:
  yaw: {goal: {alpha: 0.5}}
  roll_far: {goal: {x: 3, y: -2, gamma: 1}}
