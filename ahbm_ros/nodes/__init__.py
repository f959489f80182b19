"""Nodes of the ahbm_ros graph: thin rclpy wrappers around ahbm_ros.model."""
