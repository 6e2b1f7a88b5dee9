# CMU ballbot without arms: Table 3.1 of Nagarajan (2012), "Fast and Graceful Balancing
# Mobile Robots". SI units. Used by the planar_ballbot and ballbot_3d models.
# Body inertias are about the body's centre of mass (the thesis measured them with a
# torsional pendulum about the CoM); the planar model uses I_yy as its I_b.
r: 0.106        # m, ball radius (185 mm aluminium sphere + 12.7 mm polyurethane coat)
m_w: 2.44       # kg, ball mass
I_w: 0.0174     # kg m^2, ball moment of inertia
m_b: 51.66      # kg, body mass
l: 0.69         # m, body CoM height above the ball centre
I_xx: 12.59     # kg m^2, body roll inertia about its CoM
I_yy: 12.48     # kg m^2, body pitch inertia about its CoM
I_zz: 0.66      # kg m^2, body yaw inertia about its CoM
D_c: 3.82       # N m, Coulomb friction torque on each ball coordinate
D_v: 3.68       # N m s/rad, viscous friction coefficient on each ball coordinate
K_t: 2.128      # N m/A, ball-drive torque constant per drive direction (see drive.py)
g: 9.81         # m/s^2, gravity
# Not in the thesis: width (rad/s) of a tanh approximation of sign() in the Coulomb
# term; 0 keeps the exact (discontinuous) sign of the thesis's eq. 3.6.
coulomb_smoothing: 0.0
