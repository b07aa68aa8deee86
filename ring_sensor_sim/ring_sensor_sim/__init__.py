"""Dynamic model of an eccentric-mass DC motor on a mass-spring-damper (ROS-free library) and simulator nodes beam_node and ring_node."""
