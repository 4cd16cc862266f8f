"""The hardware path (thesis 3.3): UDP link, simulated controller, robot adapters, cameras.

* :mod:`.udp`: raw Simulink/QUARC float64 datagrams and a framed mode (sequence, stamp,
  CRC32) for our own peers; :class:`~.udp.SimClock` for ``--speed K``;
* :mod:`.robot_server`: the simulated Denso controller (``momentvs robot-server``);
* :mod:`.udp_robot`: :class:`~.udp_robot.UDPRobot`, the servo loop's adapter over UDP;
* :mod:`.cameras`: RealSense D415, OpenCV, recorded frames and the simulator as frame sources;
* :mod:`.robodk`: an optional RoboDK station adapter.

Optional device packages (pyrealsense2, robodk) are imported only when used.
"""

from momentvs.io.udp import LOOPBACK, Kind, LinkStats, SimClock, StateLayout, UDPLink, parse_address

__all__ = ["LOOPBACK", "Kind", "LinkStats", "SimClock", "StateLayout", "UDPLink", "parse_address"]
