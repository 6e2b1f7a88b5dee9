"""A minimal node run by ``ballbot_common.node_main.run`` for test_graceful_stop.py.

No timers: between messages its executor waits without a timeout, so a stop must wake
it. ``stop_probe/burst`` (Int32 n): publish n messages of 64 kB on ``stop_probe/out``,
then send itself SIGINT (or SIGTERM if n < 0) straight away -- the messages are still in
flight when the stop begins. ``stop_probe/hang`` (Float64 s): block in the callback for
s seconds (a stop then waits for it; a second signal does not).
"""
import os
import signal
import time

from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64, Int32, UInt8MultiArray

from ballbot_common.node import BallbotNode
from ballbot_common.node_main import run

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200,
                 reliability=ReliabilityPolicy.RELIABLE)
PAYLOAD = bytes(64 * 1024)


class StopProbe(BallbotNode):
    def __init__(self):
        super().__init__("stop_probe")
        self.pub = self.create_publisher(UInt8MultiArray, "stop_probe/out", QOS)
        self.create_subscription(Int32, "stop_probe/burst", self.on_burst, 10)
        self.create_subscription(Float64, "stop_probe/hang", self.on_hang, 10)
        print("stop_probe: ready", flush=True)

    def on_burst(self, msg):
        n = abs(msg.data)
        for _ in range(n):
            self.pub.publish(UInt8MultiArray(data=PAYLOAD))
        os.kill(os.getpid(), signal.SIGTERM if msg.data < 0 else signal.SIGINT)

    def on_hang(self, msg):
        print("stop_probe: hanging", flush=True)
        time.sleep(msg.data)


if __name__ == "__main__":
    run(StopProbe)
