# frame_publisher: the robot model on robot_description and its frames on /tf and
# /tf_static (what robot_state_publisher does, plus the body tilt from the state).
frame_publisher:
  ros__parameters:
    model: ballbot_3d            # ballbot_3d | ballbot_3d_arms: the URDF generated from its parameters
    robot_description: ""        # URDF text to publish instead of the generated one ("" = generate)
    publish_frequency: 50.0      # Hz of message time, at most, for the joint and body frames on /tf
    publish_base_frames: true    # odom -> base_footprint -> base_link from ballbot_state (false: another node does)
    odom_frame: odom
    footprint_frame: base_footprint
    diagnostics_period: 1.0      # wall s
