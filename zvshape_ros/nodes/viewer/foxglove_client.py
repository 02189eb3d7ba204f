"""A minimal Foxglove WebSocket client: what the tests and ``bench/bench_view.py`` use to
watch the live view (:mod:`zvshape_ros.nodes.viewer.node`) as the Foxglove app does.

Protocol (foxglove-sdk 0.30): the subprotocol ``foxglove.sdk.v1`` (the server refuses the
older ``foxglove.websocket.v1`` offered alone); JSON ``serverInfo`` and ``advertise`` from
the server; a JSON ``subscribe``; then binary ``messageData`` frames: opcode 1, the
subscription id (u32, little endian), the log time (u64 ns), the payload (JSON here).
"""

import json
import struct
import threading
import time

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


class ViewClient:
    """Connects to ``ws://127.0.0.1:<port>``; a thread collects what was subscribed to.

    ``channels`` maps each advertised topic to its advertisement; ``data`` each subscribed
    topic to a list of ``(log time [ns], decoded JSON)``, ``arrived`` to the
    ``time.monotonic()`` of each arrival.
    """

    def __init__(self, port, host="127.0.0.1", timeout=20.0):
        from websockets.sync.client import connect

        self.ws = connect(f"ws://{host}:{port}", subprotocols=SUBPROTOCOLS, open_timeout=timeout)
        self.info, self.channels, self.by_sub, self.data, self.arrived = None, {}, {}, {}, {}
        self.frames = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="view-client", daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            try:
                msg = self.ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            except Exception:  # noqa: BLE001 - the connection closed
                return
            if isinstance(msg, str):
                op = json.loads(msg)
                if op["op"] == "serverInfo":
                    self.info = op
                elif op["op"] == "advertise":
                    for ch in op["channels"]:
                        self.channels[ch["topic"]] = ch
            elif msg[0] == 1:
                sub, log_ns = struct.unpack_from("<IQ", msg, 1)
                self.frames += 1
                topic = self.by_sub[sub]
                self.data.setdefault(topic, []).append((log_ns, json.loads(msg[13:])))
                self.arrived.setdefault(topic, []).append(time.monotonic())

    def subscribe(self, *topics):
        """Subscribe to advertised ``topics``."""
        subs = []
        for topic in topics:
            sub = len(self.by_sub) + 1
            self.by_sub[sub] = topic
            subs.append({"id": sub, "channelId": self.channels[topic]["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def close(self):
        self._stop.set()
        self.ws.close()
        self._thread.join(5)
