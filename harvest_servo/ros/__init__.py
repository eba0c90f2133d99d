"""ROS 1 edge of the node (issue 11): message conversions (:mod:`.convert`), the rospy node around the ROS-free core
:mod:`harvest_servo.node` (:mod:`.node`), and the simulator on the other end of the wire (:mod:`.sim`). The ROS
Python packages come from Debian (``sh scripts/ensure_ros.sh``); without them these modules import but their
functions raise :class:`~harvest_servo.errors.ConfigurationError` naming what is missing. See docs/ros.md."""
