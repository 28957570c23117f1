image: warehouse.pgm
mode: trinary
resolution: 1.0
origin: [0.0, 0.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
reference_start: [50, 50]
reference_goal: [847, 500]
