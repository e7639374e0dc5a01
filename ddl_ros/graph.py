"""Live-graph halves of the bag tools: replay a bag onto topics, record topics into a bag."""
from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable
from pathlib import Path

import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription

from ddl_ros.bagtools import BagMessage, BagWriter, message_class, read_messages, topic_qos, write_raw_bag
from ddl_ros.conversions import stamp_msg
from ddl_ros.errors import DDLRosError

__all__ = ['Recorder', 'replay']

_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE)


def replay(path: str | Path, *, rate: float = 1.0, loop: bool = False, topics: Iterable[str] | None = None,
           wait_for_subscribers: float = 10.0, stop: threading.Event | None = None,
           context: Context | None = None, clock: float = 0.0) -> int:
    """Publish a bag's messages as they are (raw CDR) with their original spacing / ``rate``.

    Each topic is offered with the QoS its publishers offered when it was recorded (reliability,
    durability, history; reliable and volatile for bags without it). Before the first message it
    waits up to ``wait_for_subscribers`` seconds for a subscriber on *any* topic, then half a second
    more for the others to match: a topic nobody listens to costs nothing. ``clock`` (Hz, 0 = off):
    also publish ``/clock`` (rosgraph_msgs/Clock) at that steady rate with the bag time, as
    ``ros2 bag play --clock`` does, for nodes running with ``use_sim_time``. Returns the number of
    messages published (not counting /clock).
    """
    if rate <= 0:
        raise DDLRosError(f'rate must be > 0, got {rate}')
    if clock < 0:
        raise DDLRosError(f'clock must be a rate >= 0 Hz, got {clock}')
    own_context = context is None
    context = context or Context()
    if own_context:
        rclpy.init(context=context)
    node = rclpy.create_node('ddl_bag_replay', context=context)
    published = 0
    publishers: dict[str, Publisher] = {}
    ticking = threading.Event()
    ticker: threading.Thread | None = None
    try:
        first = list(read_messages(path, topics=topics))
        if not first:
            raise DDLRosError(f'{path} has no messages to replay')
        recorded = topic_qos(path)
        for message in first:
            if message.topic not in publishers:
                publishers[message.topic] = node.create_publisher(
                    message_class(message.msgtype), message.topic, recorded.get(message.topic, _QOS))
        deadline = time.monotonic() + wait_for_subscribers
        while time.monotonic() < deadline and not any(p.get_subscription_count() for p in publishers.values()):
            time.sleep(0.05)
        settle = min(deadline, time.monotonic() + 0.5)
        while time.monotonic() < settle and not all(p.get_subscription_count() for p in publishers.values()):
            time.sleep(0.05)
        # Bag time now: advanced by the player as it goes, read by the /clock thread.
        bag_now = [first[0].timestamp, time.monotonic()]
        if clock:
            from rosgraph_msgs.msg import Clock
            clock_publisher = node.create_publisher(Clock, '/clock', _QOS)

            def tick() -> None:
                period = 1.0 / clock
                while not ticking.is_set():
                    stamp, since = bag_now
                    clock_publisher.publish(Clock(clock=stamp_msg(int(stamp + (time.monotonic() - since) * 1e9 * rate))))
                    ticking.wait(period)
            ticker = threading.Thread(target=tick, name='ddl_bag_clock', daemon=True)
            ticker.start()
        while True:
            start_wall, start_bag = time.monotonic(), first[0].timestamp
            for message in first:
                if stop is not None and stop.is_set():
                    return published
                due = start_wall + (message.timestamp - start_bag) / 1e9 / rate
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                bag_now[:] = [message.timestamp, time.monotonic()]
                publishers[message.topic].publish(message.rawdata)
                published += 1
            if not loop:
                return published
    finally:
        ticking.set()
        if ticker is not None:
            ticker.join(timeout=2.0)
        # A reliable writer destroyed with unacknowledged samples discards them: without this
        # wait the bag's last messages could be lost.
        for publisher in publishers.values():
            publisher.wait_for_all_acked(Duration(seconds=5))
        node.destroy_node()
        if own_context:
            rclpy.try_shutdown(context=context)


class Recorder:
    """Subscribes (raw) to topics. With ``out``, writes each message into a new rosbag2 there as it
    arrives (as ``ros2 bag record`` does: memory stays flat, and ``close`` finishes the bag);
    without, keeps them in ``messages`` for ``save``."""

    def __init__(self, topics: Iterable[str], *, out: str | Path | None = None, storage: str = 'sqlite3',
                 context: Context | None = None, type_timeout: float = 30.0, types: dict[str, str] | None = None):
        self.topics = list(topics)
        # First, so that an output folder that exists fails before anything starts.
        self._writer = None if out is None else BagWriter(out, storage=storage)
        self._own_context = context is None
        self.context = context or Context()
        if self._own_context:
            rclpy.init(context=self.context)
        self.node = rclpy.create_node('ddl_bag_record', context=self.context)
        self.messages: list[BagMessage] = []
        #: Messages received per topic (kept or written).
        self.counts: Counter[str] = Counter()
        self._lock = threading.Lock()
        self._types = dict(types or {})
        self._type_deadline = time.monotonic() + type_timeout
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._subscribed: set[str] = set()
        self._subscriptions: dict[str, Subscription] = {}
        #: Each topic's publishers' QoS when it was subscribed (written into the bag).
        self.offered: dict[str, list[QoSProfile]] = {}
        self._subscribe_known()

    def _subscribe_known(self) -> None:
        graph = dict((name, types[0]) for name, types in self.node.get_topic_names_and_types())
        for topic in self.topics:
            if topic in self._subscribed:
                continue
            msgtype = self._types.get(topic) or graph.get(topic)
            if msgtype is None:
                continue
            self._types[topic] = msgtype
            # As rosbag2 does: reliable only if every publisher offers it (a best-effort camera
            # driver would never match a reliable subscription), transient local only if every
            # publisher offers that (then latched messages, /tf_static or a camera_info, arrive too).
            profiles = [info.qos_profile for info in self.node.get_publishers_info_by_topic(topic)]
            reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
            latched = bool(profiles) and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
            self.offered[topic] = profiles
            if self._writer is not None:
                self._writer.add_topic(topic, msgtype, profiles)
            self._subscriptions[topic] = self.node.create_subscription(
                message_class(msgtype), topic, self._store(topic, msgtype), qos, raw=True)
            self._subscribed.add(topic)

    def _store(self, topic: str, msgtype: str) -> Callable[[bytes], None]:
        def store(raw: bytes) -> None:
            with self._lock:
                self.counts[topic] += 1
                if self._writer is not None:
                    self._writer.write(topic, msgtype, time.time_ns(), bytes(raw))
                else:
                    self.messages.append(BagMessage(topic, msgtype, time.time_ns(), bytes(raw)))
        return store

    def spin(self, *, duration: float | None = None, stop: threading.Event | None = None) -> None:
        """Record until ``duration`` seconds passed or ``stop`` is set."""
        end = time.monotonic() + duration if duration is not None else float('inf')
        while time.monotonic() < end and not (stop is not None and stop.is_set()):
            if len(self._subscribed) < len(self.topics):
                self._subscribe_known()
            self.executor.spin_once(timeout_sec=0.05)

    @property
    def ready(self) -> bool:
        return len(self._subscribed) == len(self.topics)

    def matched(self, topic: str) -> int:
        """Publishers this recorder's subscription to ``topic`` is matched with (0 if not subscribed)."""
        subscription = self._subscriptions.get(topic)
        return 0 if subscription is None else int(subscription.get_publisher_count())

    def silent_topics(self) -> list[str]:
        """Requested topics that got no message (never published, or nothing matched)."""
        with self._lock:
            return [topic for topic in self.topics if not self.counts[topic]]

    @property
    def received(self) -> int:
        with self._lock:
            return sum(self.counts.values())

    def save(self, path: str | Path, *, storage: str = 'sqlite3') -> int:
        """Write the kept messages as a new rosbag2 (a recorder without ``out``)."""
        if self._writer is not None:
            raise DDLRosError(f'this recorder writes {self._writer.path} as it goes; close() finishes it')
        with self._lock:
            messages = sorted(self.messages, key=lambda m: m.timestamp)
        return write_raw_bag(path, messages, storage=storage, qos=self.offered)

    def close(self) -> None:
        """Stop listening; with ``out``, finish the bag (its metadata: then it is readable)."""
        try:
            self.executor.shutdown()
            self.node.destroy_node()
            if self._own_context:
                rclpy.try_shutdown(context=self.context)
        finally:
            if self._writer is not None:
                with self._lock:
                    self._writer.close()
