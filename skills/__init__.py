"""Skills: find_object, command parsing (text, voice), ROS 2 nodes, and the `legs` command line."""
