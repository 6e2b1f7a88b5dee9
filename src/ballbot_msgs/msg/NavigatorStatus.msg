# Navigator state, published at 2 Hz or faster.
std_msgs/Header header
string state                     # idle | planning | executing | recovering | succeeded | failed
geometry_msgs/PoseStamped goal   # current goal, frame "map"
int32 active_policy              # id of the running motion policy, -1 if none
MotionPolicyId active_policy_id  # the running policy's palette entry and placement
float64 cost_to_goal             # s (fastest-time cost) or m (shortest-path cost), from the policy tree
float64 distance_remaining       # m, straight-line ball distance to the goal
string last_error                # empty if none
