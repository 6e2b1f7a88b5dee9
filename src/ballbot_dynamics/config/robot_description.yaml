# Shape of the robot for its URDF (robot_description): what neither the dynamic models
# nor the robot description need. Masses, inertias, the ball radius, the body's CoM and
# the arm geometry come from ballbot.yaml / ballbot_arms.yaml; the body's radius and
# height, the legs and the sensor mounts from robot.yaml (ballbot_dynamics.load_robot).
# SI units.
body:
  bottom: 0.09           # m above the ball centre, lower edge of the shell around the drive (assumed)
legs:
  radius: 0.012          # m, screw radius (assumed)
  hoof_radius: 0.025     # m, ball caster at each hoof (assumed)
arms:
  radius: 0.02           # m, aluminium tube (assumed)
  hand_radius: 0.04      # m, end mass drawn as a sphere (assumed)
laser:
  size: [0.05, 0.05, 0.07]  # m, URG-04LX class housing (x, y, z)
