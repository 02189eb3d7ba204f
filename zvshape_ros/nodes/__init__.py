"""Thin rclpy glue: one module per node, plus the launcher and the setpoint loop."""
