"""Shared plain-Python code of the friction workspace.

- :mod:`friction_io.bag`: read and write rosbag2 files (mcap, sqlite3) with rosbags, with the
  friction_msgs types registered from their installed .msg definitions.
- :mod:`friction_io.convert`: one dict of fields -> rosbags or rclpy message, so an offline tool
  and a live node publish exactly the same content.
- :mod:`friction_io.cli`: user-facing errors without tracebacks, progress bars.

Nothing here imports rclpy at module level.
"""
