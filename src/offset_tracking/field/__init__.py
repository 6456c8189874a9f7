"""Field: the project meeting real robots — a logged run evaluated against a path
(:mod:`.evaluate`), a law replayed open-loop on it (:mod:`.replay`), and the ROS 2 nodes: the
tracking node (:mod:`.ros_node`, its logic in :mod:`.tracking_core`) and the simulated robot
(:mod:`.sim_robot`, its plant in :mod:`.sim_plant`), their parameters (:mod:`.node_params`), and
the pair started together (:mod:`.ros_pair`). Only the node modules and :mod:`.ros_support` import
rclpy (the ``ros`` extra)."""
