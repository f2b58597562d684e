# The TV bounds the thesis' presets and our suites have used so far (docs/architecture.md,
# the values we chose where the thesis' appendix is missing): a TV brakes at up to 3 m/s^2 and moves
# across the road gently. The family option `tv_bounds=thesis` puts them on every draw.
tv_model:
  accel: [-3.0, 2.0]           # total longitudinal acceleration, noise included [m/s^2]
  lateral_accel: [-0.25, 0.25] # total lateral acceleration [m/s^2]
  lateral_speed: [-1.0, 1.0]   # [m/s]
