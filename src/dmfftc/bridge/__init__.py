"""The ROS 2 bridge: ROS 2 messages over Cyclone DDS, without ROS installed.

``dmfftc ros2 CONFIG.toml`` runs the controller node (:mod:`dmfftc.bridge.node`),
``dmfftc ros2-sim SCENARIO`` a simulated robot on the same wire
(:mod:`dmfftc.bridge.sim`). Message types are in :mod:`dmfftc.bridge.messages`,
the wire conventions in :mod:`dmfftc.bridge.wire`. Needs the ``ros2`` extra
(``cyclonedds``).
"""
