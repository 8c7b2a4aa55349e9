# Panoramic features of one node: 36 views = 12 headings x 3 elevations, 30 degrees apart,
# ordered as in R2R: index = 12 * elevation_level + heading_index, elevation_level 0/1/2 for
# -30/0/+30 degrees, heading_index k for the view whose direction has yaw 90 - k * 30 degrees
# (map frame; R2R counts its headings clockwise from +y).

std_msgs/Header header             # stamp of capture; frame_id is the map frame
string node_id                     # node the panorama was taken at
float64 robot_yaw                  # [rad] the robot's yaw at the node, map frame (REP 103)
uint32 num_views                   # 36
uint32 feature_dim                 # F, feature values per view
float32[] features                 # row-major num_views x feature_dim
