#!/usr/bin/env python3
"""fault_driver.py: a minimal rclpy arm driver whose joint_states a test can break on command.

The ROS 2 tests (tests/suite/ros.rs) use it where ../shared/ros/fake_aloha.py cannot misbehave:
NaN positions, a silent stream in a live process, a resume at a moved pose, other joint names, and a
BEST_EFFORT joint_states publisher (SensorDataQoS-like drivers).

Publishes /follower_{left,right}/joint_states (sensor_msgs/JointState) at --rate Hz with --names
(6 arm joints + gripper) and the pose --initial (7 numbers); the arms do not follow commands (a driver
with torque off). Subscribes /follower_{left,right}/commands/joint_group (reliable, depth 10) and
/mobile_base/cmd_vel (reliable, depth 1) and logs every message as a JSON line
{"wall", "topic", "msg"} to --log ("wall" = time.time() at the callback).

Control lines on stdin, each answered with "ack LINE" on stdout once applied:
  nan            the left arm's positions become NaN (the right arm stays valid)
  ok             valid positions again
  silent         stop publishing joint_states (the process and its subscriptions stay)
  publish        publish again
  pose JSON      set both arms' 7 positions, e.g. pose [0.3,-0.6,0.9,0,-0.3,0,0.62]
Prints "fault_driver ready" once every publisher and subscription exists; exits 0 on SIGTERM or EOF.
"""

import argparse
import json
import math
import signal
import sys
import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from geometry_msgs.msg import Twist
from interbotix_xs_msgs.msg import JointGroupCommand
from sensor_msgs.msg import JointState

ARMS = ["follower_left", "follower_right"]


class Driver(Node):
    def __init__(self, args):
        super().__init__("fault_driver")
        self.args = args
        self.lock = threading.Lock()
        self.pose = list(args.initial)
        self.nan = False
        self.silent = False
        self.log = open(args.log, "w", buffering=1, encoding="utf-8") if args.log else None
        rel = (ReliabilityPolicy.BEST_EFFORT if args.reliability == "best_effort"
               else ReliabilityPolicy.RELIABLE)
        js_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=rel)
        cmd_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE)
        vel_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                             reliability=ReliabilityPolicy.RELIABLE)
        self.pubs = {a: self.create_publisher(JointState, f"/{a}/joint_states", js_qos) for a in ARMS}
        for a in ARMS:
            topic = f"/{a}/commands/joint_group"
            self.create_subscription(
                JointGroupCommand, topic,
                lambda m, info=None, t=topic: self.record(t, {"name": m.name, "cmd": list(m.cmd)}),
                cmd_qos)
        self.create_subscription(
            Twist, "/mobile_base/cmd_vel",
            lambda m: self.record("/mobile_base/cmd_vel",
                                  {"linear": {"x": m.linear.x}, "angular": {"z": m.angular.z}}),
            vel_qos)

    def record(self, topic, msg):
        rec = {"wall": time.time(), "topic": topic, "msg": msg}
        line = json.dumps(rec, separators=(",", ":")) + "\n"
        with self.lock:
            if self.log is not None:
                self.log.write(line)

    def publish(self):
        with self.lock:
            if self.silent:
                return
            pose, nan = list(self.pose), self.nan
        stamp = self.get_clock().now().to_msg()
        for a in ARMS:
            js = JointState()
            js.header.stamp = stamp
            js.name = self.args.names
            js.position = [math.nan] * 7 if (nan and a == ARMS[0]) else pose
            js.velocity = [0.0] * 7
            js.effort = [0.0] * 7
            self.pubs[a].publish(js)

    def control(self, line):
        word, _, rest = line.partition(" ")
        with self.lock:
            if word == "nan":
                self.nan = True
            elif word == "ok":
                self.nan = False
            elif word == "silent":
                self.silent = True
            elif word == "publish":
                self.silent = False
            elif word == "pose":
                pose = [float(v) for v in json.loads(rest)]
                assert len(pose) == 7, "pose needs 7 numbers"
                self.pose = pose
            else:
                raise ValueError(f"unknown control line {line!r}")
        print(f"ack {line}", flush=True)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--domain-id", type=int, required=True)
    p.add_argument("--log", default=None)
    p.add_argument("--rate", type=float, default=100.0)
    p.add_argument("--reliability", choices=["reliable", "best_effort"], default="reliable")
    p.add_argument("--names", default="waist,shoulder,elbow,forearm_roll,wrist_angle,wrist_rotate,gripper")
    p.add_argument("--initial", default="[0.0,-0.96,1.16,0.0,-0.3,0.0,0.6197]")
    args = p.parse_args()
    args.names = args.names.split(",")
    args.initial = [float(v) for v in json.loads(args.initial)]
    assert len(args.names) == 7 and len(args.initial) == 7

    rclpy.init(domain_id=args.domain_id, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    node = Driver(args)
    executor = SingleThreadedExecutor()
    executor.add_node(node)

    def ticker():
        period = 1.0 / args.rate
        next_t = time.monotonic()
        while not stop.is_set():
            node.publish()
            next_t += period
            delay = next_t - time.monotonic()
            if delay < -period:
                next_t = time.monotonic()
            elif delay > 0:
                stop.wait(delay)

    def reader():
        for line in sys.stdin:
            if line.strip():
                node.control(line.strip())
        stop.set()

    threading.Thread(target=ticker, daemon=True).start()
    threading.Thread(target=reader, daemon=True).start()
    print("fault_driver ready", flush=True)
    try:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
    finally:
        if node.log is not None:
            with node.lock:
                node.log.close()
                node.log = None
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
