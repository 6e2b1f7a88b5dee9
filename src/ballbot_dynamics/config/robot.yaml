# The CMU ballbot's geometry beyond the dynamic model's parameters (ballbot.yaml,
# ballbot_arms.yaml): body, legs and sensor mounts. The one robot description every
# package reads (ballbot_dynamics.robot.load_robot): the simulator, the leg controller,
# the planner's footprint and the URDF. SI units; body frame: origin at the ball
# centre, z along the body axis, x toward the body's front (its heading). Numbers marked
# "assumed" are not given in the thesis.
body:
  radius: 0.184                # m, body cylinder radius (0.368 m diameter, thesis 3.2)
  height: 1.5                  # m, body top above the floor (about 1.5 m tall)
legs:
  azimuths: [0.0, 2.0943951023931953, -2.0943951023931953]  # rad, leg 1 front, 120 deg apart
  attach_radius: 0.18          # m, screw top from the body axis
  attach_height: 0.2           # m, above the ball centre along the body axis (assumed)
  splay: 0.2617993877991494    # rad (15 deg), screw axis outwards from the body axis (assumed)
  max_length: 0.4              # m, screw travel
imu:
  height: 0.5                  # m, above the ball centre on the body axis (assumed)
laser:
  height: 0.7                  # m, scan plane above the floor (thesis: about 0.7 m)
  forward: 0.2                 # m, ahead of the body axis (front-mounted, assumed)
