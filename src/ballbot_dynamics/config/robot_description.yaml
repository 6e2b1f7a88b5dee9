# Shape of the robot for its URDF (robot_description): what the dynamic models do not
# need. Masses, inertias, the ball radius, the body's CoM and the arm geometry come from
# ballbot.yaml / ballbot_arms.yaml; the legs and the sensor mounts from the hardware
# parameters (ballbot_dynamics.description.hardware_parameters). SI units.
body:
  radius: 0.184          # m, body shell (0.368 m diameter, thesis 3.2)
  top: 1.5               # m above the floor, top of the body (thesis 3.2: about 1.5 m tall)
  bottom: 0.09           # m above the ball centre, lower edge of the shell around the drive (assumed)
legs:
  radius: 0.012          # m, screw radius (assumed)
  hoof_radius: 0.025     # m, ball caster at each hoof (assumed)
arms:
  radius: 0.02           # m, aluminium tube (assumed)
  hand_radius: 0.04      # m, end mass drawn as a sphere (assumed)
laser:
  size: [0.05, 0.05, 0.07]  # m, URG-04LX class housing (x, y, z)
