"""What the benchmarks that run the node suite share: waiting until it streams.

``MoveClient.wait_ready`` sees the player's action server and the shaper's service, which
serve before the rig is up; a goal sent then waits the player's ``rig_wait`` (5 s) for a
carriage state and fails with "no rig" when the rig takes longer to start (seen on a
loaded 2-core machine: 12 s). The player streams its hold setpoints once it has the
rig's state, so a setpoint seen means both are up.
"""


def wait_streaming(client, timeout=120.0):
    """Spin ``client`` (a :class:`~zvshape_ros.suite.client.MoveClient`) until a setpoint of
    its suite arrives; ``""`` then, else what is missing."""
    from zvshape_interfaces.msg import Setpoint
    from zvshape_ros import names
    from zvshape_ros.nodes import qos

    seen = []
    sub = client.node.create_subscription(Setpoint, names.SETPOINT_TOPIC,
                                          lambda m: seen.append(1), qos.STREAM_IN_QOS)
    try:
        if client.spin_until(lambda: seen, timeout):
            return ""
        return (f"no setpoint on {names.resolve(names.SETPOINT_TOPIC, client.namespace)} within "
                f"{timeout:g} s: the player has no carriage state (is the rig running?)")
    finally:
        client.node.destroy_subscription(sub)


def wait_ready(client, timeout=120.0, record=True):
    """``client.wait_ready`` and :func:`wait_streaming`; ``""`` or what is missing."""
    return client.wait_ready(timeout, record=record) or wait_streaming(client, timeout)
