"""The ROS-free core of the robot node (issue 11): plain, timestamped records in (images, camera models, the camera
pose), the configured perception -> estimation -> controller -> safety stages, a watchdog, and plain records out
(the command with its frame id, detections, status, latency). ``harvest_servo.ros`` wraps it for ROS 1; a ROS 2
(rclpy) wrapper reuses it unchanged (docs/ros.md).

* :mod:`.records` — the records in and out, :class:`~.records.NodeStatus`;
* :mod:`.watchdog` — stream stopped, time jumps, the smooth halt;
* :mod:`.citrus_core` — :class:`~.citrus_core.CitrusNodeCore`, the citrus system (Mehta 2016) on a velocity
  interface;
* :mod:`.synthetic` — :class:`~.synthetic.SyntheticCitrusSim`, the simulator on the other end of the wire
  (kinematic free-flying camera, rendered synthetic images);
* :mod:`.tomato_core` — :class:`~.tomato_core.TomatoNodeCore`, the tomato SCARA (Wang et al.) on joint setpoints;
* :mod:`.tomato_sim` — :class:`~.tomato_sim.SyntheticTomatoSim`, its kinematic sim with rendered ETH / EIH cameras;
* :mod:`.configs` — the node's configuration (a validated :class:`~harvest_servo.config.schema.RunConfig`).
"""
