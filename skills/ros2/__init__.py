"""The skill as ROS 2 nodes: message conversions, the mapper-side node (``/find_object`` action server,
map topics), the robot adapter (Base / Torso / CameraRig over the robot node's topics), the action
client and ``legs ros2``. The robot-side node is hardware/ros2_robot.py. See docs/ros2.md."""
