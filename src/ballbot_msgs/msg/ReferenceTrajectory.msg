# A planned motion for the outer loop to track (planner/navigator -> outer_loop).
# Points are at increasing time_from_start; header.stamp is when point 0 applies
# (zero stamp: start on receipt).
std_msgs/Header header           # frame_id: "odom" or "map"
ReferencePoint[] points
bool has_arms                    # arm_angles are meaningful
MotionPolicyId policy            # the motion policy it came from (id -1 if none)
