# Transforms between coordinate frames, as published on /tf and /tf_static: each one gives the pose of
# child_frame_id in header.frame_id at header.stamp.
geometry_msgs/TransformStamped[] transforms
