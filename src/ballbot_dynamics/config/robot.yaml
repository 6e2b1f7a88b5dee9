# The CMU ballbot's geometry beyond the dynamic model's parameters (ballbot.yaml,
# ballbot_arms.yaml): body, legs and sensor mounts. The one robot description every
# package reads (ballbot_dynamics.robot.load_robot): the simulator, the leg controller,
# the planner's footprint and the URDF. SI units; body frame: origin at the ball
# centre, z along the body axis, x toward the body's front (its heading). Numbers marked
# "assumed" are not given in the thesis. The actuator limits are the robot's too: the
# simulator saturates its commands at them and the URDF states them.
body:
  radius: 0.184                # m, body cylinder radius (0.368 m diameter, thesis 3.2)
  height: 1.5                  # m, body top above the floor (about 1.5 m tall)
  bottom: 0.106                # m above the ball centre, the body shell's lower edge (assumed: the
                               # ball's top; below it the ball is what touches an obstacle)
drive:
  max_current: 30.0            # A, per roller motor amplifier limit (assumed; 20 A cannot hold the
                               # thesis's 1.16 m/s against Table 3.1's ball friction:
                               # K_t x 20 A = 42.6 N m < D_c + D_v v / r = 44.1 N m)
yaw:
  max_torque: 10.0             # N m, yaw drive motor (assumed)
legs:
  azimuths: [0.0, 2.0943951023931953, -2.0943951023931953]  # rad, leg 1 front, 120 deg apart
  attach_radius: 0.18          # m, screw top from the body axis
  attach_height: 0.2           # m, above the ball centre along the body axis (assumed)
  splay: 0.2617993877991494    # rad (15 deg), screw axis outwards from the body axis (assumed)
  max_length: 0.4              # m, screw travel
  max_speed: 0.1               # m/s, screw speed limit (assumed)
  stall_force: 200.0           # N, hoof force at which an extending screw motor stalls (assumed;
                               # three stalled legs then carry about the robot's weight)
arms:
  # rad, joint limits of arm_left_1, arm_left_2, arm_right_1, arm_right_2 (assumed):
  # joint 1 swings forward (+) and back, joint 2 towards +y for both arms (outwards
  # for the left, inwards for the right); kept clear of joint 2 = +-pi/2, where
  # the point-mass arm model's mass matrix becomes singular.
  lower: [-1.0, -0.3, -1.0, -1.3]
  upper: [2.0, 1.3, 2.0, 0.3]
  max_torque: 20.0             # N m per joint (assumed)
imu:
  height: 0.5                  # m, above the ball centre on the body axis (assumed)
laser:
  height: 0.7                  # m, scan plane above the floor (thesis: about 0.7 m)
  forward: 0.2                 # m, ahead of the body axis (front-mounted, assumed)
