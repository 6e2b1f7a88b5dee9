# Identifies one instantiated motion policy of the navigator's library.
int32 id                 # index in the instantiated library, -1 for none
int32 palette_index      # which palette policy it instantiates
string primitive         # primitive name, e.g. "straight_1m"
float64 x                # m, map frame, placement of the policy's start
float64 y                # m
float64 heading          # rad, one of 0, pi/2, pi, 3pi/2
