# Planar cart-pole (Table 4.1 of Nagarajan (2012) lists it without numbers).
# Parameters of the classic benchmark of Barto, Sutton and Anderson, "Neuronlike
# adaptive elements that can solve difficult learning control problems", IEEE SMC 1983:
# 1 kg cart, 0.1 kg uniform pole of half-length 0.5 m, g = 9.8 m/s^2. SI units.
m_c: 1.0        # kg, cart mass
m_p: 0.1        # kg, pole mass
l: 0.5          # m, pivot to pole CoM (half the 1 m pole)
I_p: 0.0083333333333333  # kg m^2, pole inertia about its CoM, m_p (2 l)^2 / 12
g: 9.8          # m/s^2
# Friction on the cart coordinate (Barto et al. also ran it frictionless here).
D_c: 0.0        # N, Coulomb friction force
D_v: 0.0        # N s/m, viscous friction coefficient
coulomb_smoothing: 0.0  # m/s, tanh width of sign(); 0 = exact sign
