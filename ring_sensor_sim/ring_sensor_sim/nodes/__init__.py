"""Thin rclpy nodes of the simulated rigs (``beam_node``, ``ring_node``); see doc/nodes.md."""
