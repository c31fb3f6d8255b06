"""ROS 2 on the project's wire: rmw_zenoh's conventions, CDR messages, the adapter, MCAP.

- :mod:`rollerctl.ros.rmw_zenoh`: key expressions, liveliness tokens, QoS strings, GIDs
  and the sample attachment, as ``ros2/rmw_zenoh``'s ``docs/design.md`` writes them.
- :mod:`rollerctl.ros.types`: the ROS 2 message types used (rosbags' Jazzy type store),
  their DDS names, RIHS01 hashes, ``ros2msg`` definitions and CDR encoding.
- :mod:`rollerctl.ros.mapping`: project messages <-> ROS 2 messages and topic names.
- :mod:`rollerctl.ros.adapter`: ``rollerctl ros``, the process that joins a ROS 2 graph.
- :mod:`rollerctl.ros.record`: ``rollerctl record``, every key of a running system to MCAP.

Needs the ``ros`` extra (``pip install 'rollerctl[ros]'``); see ``docs/ros2.md``.
"""
