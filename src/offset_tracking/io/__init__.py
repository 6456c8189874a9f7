"""Files in and out: reference paths (:mod:`.paths`: CSV, NMEA, GeoJSON, Fields2Cover, rosbag2),
logged runs (:mod:`.run`, :mod:`.logs`; rosbag2 in :mod:`.rosbag`), ROS 2 message conversions
(:mod:`.ros_messages`), and the CSV dialect, run log and tidy tables every one of them shares
(:mod:`.tables`)."""
