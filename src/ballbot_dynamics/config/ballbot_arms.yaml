# CMU ballbot with two 2-DOF arms: Table A.1 of Nagarajan (2012). SI units.
# Used by the ballbot_3d_arms model. Table A.1 lists no friction or drive constants;
# the ball drive is the same as without arms, so D_c, D_v, K_t are Table 3.1's.
r: 0.106        # m, ball radius
m_w: 2.44       # kg, ball mass
I_w: 0.0174     # kg m^2, ball moment of inertia
m_b: 70.3       # kg, body mass (with the arms' drive units and shoulders)
l: 0.87         # m, body CoM height above the ball centre
I_xx: 12.59     # kg m^2, body roll inertia about its CoM
I_yy: 12.48     # kg m^2, body pitch inertia about its CoM
I_zz: 0.66      # kg m^2, body yaw inertia about its CoM
m_a: 1.0        # kg, point mass at each arm's end (the real arms take up to 2 kg)
l_a: 0.55       # m, shoulder joint to the arm's end mass
d_y: 0.18415    # m, lateral offset of each shoulder from the body axis (+ left, - right)
d_z: 1.3        # m, shoulder height above the ball centre, along the body axis
# Arm inertias about the end mass, in the arm frame (x along the forward swing
# direction, z along the arm). Added to the point mass as a rigid body rotating with
# the arm; set them to 0 for the pure point-mass model.
I_a_xx: 0.0016  # kg m^2
I_a_yy: 0.0016  # kg m^2
I_a_zz: 0.0010  # kg m^2
D_c: 3.82       # N m, Coulomb friction torque on each ball coordinate (Table 3.1)
D_v: 3.68       # N m s/rad, viscous friction coefficient (Table 3.1)
K_t: 2.128      # N m/A, ball-drive torque constant per drive direction (Table 3.1)
g: 9.81         # m/s^2
coulomb_smoothing: 0.0  # rad/s, see ballbot.yaml
