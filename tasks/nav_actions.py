"""The navigation action space, in one place: ids and step sizes (habitat's ImageNav:
STOP, MOVE_FORWARD 0.25 m, TURN_LEFT / TURN_RIGHT 30 deg; docs/reference.md §1).

A light module (standard library only), so that agents and tools can name actions
without importing the simulator.
"""

STOP, FORWARD, LEFT, RIGHT = 0, 1, 2, 3
NAMES = ("STOP", "FORWARD", "LEFT", "RIGHT")
FORWARD_STEP = 0.25
"""Metres per FORWARD."""
TURN_STEP = 30.0
"""Degrees per LEFT / RIGHT (LEFT turns counter-clockwise, +yaw in MiniWorld)."""
