"""Monte Carlo localization of the ballbot on an occupancy grid, and its frames (ROS-free core).

Modules (no rclpy import; the nodes in ``nodes/`` only convert messages):

* ``grid``: an occupancy grid as received on ``map`` (nav_msgs/OccupancyGrid fields).
* ``likelihood_field``: the laser's likelihood-field model on that grid.
* ``motion_model``: the ball-encoder odometry motion model (omnidirectional).
* ``particle_filter``: the particle filter (KLD or fixed-size resampling, random
  particles when the fit drops, pose clusters).
* ``localizer``: the bookkeeping around it (odometry history and its restarts,
  update thresholds, initial pose, global localization, ``map -> odom``).
* ``tf_buffer``: a transform buffer for ``/tf`` and ``/tf_static`` (lookups at a time).
"""
