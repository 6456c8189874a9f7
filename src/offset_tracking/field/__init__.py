"""Field: the project meeting real robots — a logged run evaluated against a path
(:mod:`.evaluate`), a law replayed open-loop on it (:mod:`.replay`), and the ROS 2 node
(:mod:`.ros_node`)."""
