# LQR design weights of the balancing cascade (lqr.py), shared by balance_controller
# (inner loop: body-angle tracking) and outer_loop (position/velocity -> desired lean),
# so both loops come from one state-feedback design. Bryson weights: the largest
# acceptable size of each state and of the ball torque; gains are computed at start-up
# from ballbot_dynamics' linearization (never pasted).
max_position: 0.05     # m, ball position error
max_lean: 0.01         # rad, body lean
max_velocity: 0.1      # m/s, ball velocity
max_lean_rate: 0.1     # rad/s, body lean rate
max_torque: 10.0       # N m, generalized ball torque
ki_rate: 0.5           # 1/s, inner integral gain as a fraction of the angle gain (0: none)
