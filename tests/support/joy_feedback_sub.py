#!/usr/bin/env python3
"""joy_feedback_sub.py: stands in for the joy node's feedback side in the ROS 2 tests.

The ROS 2 joy node subscribes joy/set_feedback as sensor_msgs/JoyFeedback (reliable, depth 10) and
plays each rumble message for up to 1 s; ROS 1's joy_linux takes sensor_msgs/JoyFeedbackArray. This
node subscribes --topic with the type --type and logs every message as a JSON line
{"wall", "topic", "feedback": [{"type", "id", "intensity"}, ...]} to --log ("wall" = time.time() at
the callback). Prints "joy_feedback_sub ready" once the subscription exists; exits 0 on SIGTERM.
"""

import argparse
import json
import signal
import sys
import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from sensor_msgs.msg import JoyFeedback, JoyFeedbackArray


class Sub(Node):
    def __init__(self, args):
        super().__init__("joy_feedback_sub")
        self.lock = threading.Lock()
        self.log = open(args.log, "w", buffering=1, encoding="utf-8")
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE)
        if args.type == "JoyFeedback":
            self.create_subscription(JoyFeedback, args.topic,
                                     lambda m: self.record(args.topic, [m]), qos)
        else:
            self.create_subscription(JoyFeedbackArray, args.topic,
                                     lambda m: self.record(args.topic, list(m.array)), qos)

    def record(self, topic, items):
        rec = {
            "wall": time.time(),
            "topic": topic,
            "feedback": [{"type": f.type, "id": f.id, "intensity": f.intensity} for f in items],
        }
        with self.lock:
            if self.log is not None:
                self.log.write(json.dumps(rec, separators=(",", ":")) + "\n")


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--domain-id", type=int, required=True)
    p.add_argument("--log", required=True)
    p.add_argument("--topic", default="/mobile_base/joy/set_feedback")
    p.add_argument("--type", choices=["JoyFeedback", "JoyFeedbackArray"], default="JoyFeedback")
    args = p.parse_args()
    rclpy.init(domain_id=args.domain_id, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    node = Sub(args)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    print("joy_feedback_sub ready", flush=True)
    try:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
    finally:
        with node.lock:
            node.log.close()
            node.log = None
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
