# TV bounds of real highway traffic (issue 14; `tv_bounds=realistic` on a family):
# - braking down to -8 m/s^2: a passenger car's emergency braking on dry asphalt (about
#   0.8 g; the value responsibility-sensitive safety takes for a lead car braking,
#   Shalev-Shwartz et al., "On a formal model of safe and scalable self-driving cars", 2017);
# - lateral acceleration up to 1 m/s^2 and lateral speed up to 1.5 m/s: measured highway
#   lane changes stay within these (the highD drone dataset, Krajewski et al., ITSC 2018,
#   lane changes of some 4-8 s across a 3.5-3.75 m lane; Toledo and Zohar, "Modeling
#   duration of lane changes", Transportation Research Record 1999, 2007: a mean of 4.6 s,
#   about 0.8 m/s on average and roughly twice that at the peak of the S-shaped path).
tv_model:
  accel: [-8.0, 2.0]
  lateral_accel: [-1.0, 1.0]
  lateral_speed: [-1.5, 1.5]
