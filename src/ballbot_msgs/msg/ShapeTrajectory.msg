# Planned shape trajectory q_s(t) of a shape-accelerated system, sampled in time.
string model                     # ballbot_dynamics model name
string[] shape_names             # e.g. [phi_x, phi_y] or with arms 6 names
float64[] time                   # s, sample times (N)
float64[] values                 # rad, row-major N x len(shape_names)
float64[] rates                  # rad/s, same layout
float64[] accels                 # rad/s^2, same layout
