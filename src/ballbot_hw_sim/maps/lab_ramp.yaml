image: lab.pgm
mode: trinary
resolution: 0.05
origin:
- -0.1
- -0.1
- 0.0
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
# the lab on a floor rising by 4 deg towards +x (hw_sim's floor; nav2 ignores these keys)
incline: 0.06981317007977318
incline_direction: 0.0
