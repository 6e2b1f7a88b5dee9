"""``./ballbot bag record|play|info``: rosbag2 (MCAP storage) with rclpy and ``rosbags``.

Also runnable as ``python -m ballbot_bringup.bag record|play|info ...`` (what the
launcher starts for ``./ballbot launch sim record:=DIR``, see ``recorder_command``).

record
    Subscribes raw (CDR bytes, no deserialization) to every topic -- or the ``--topics``
    given -- with a QoS matched to the publishers' (best effort if any publisher is,
    transient local if all are, so the latched ``map`` arrives), rediscovering topics
    that appear later. Callbacks only queue; one writer thread writes the bag, so a
    slow disk never stalls reception. SIGINT/SIGTERM (or ``--duration``, or
    ``Recorder.stop()``) drains what DDS has already delivered, then closes the bag
    (MCAP summary + metadata.yaml) and prints the per-topic counts. Timestamps are the
    middleware's receive times (system clock), as rosbag2's.
play
    Republishes the raw bytes with the original inter-message timing, scheduled on the
    monotonic clock from the first message (no cumulative sleep drift); ``--rate``,
    ``--topics``, ``--clock HZ`` (rosgraph_msgs/Clock from bag time), ``--loop``,
    ``--start-paused`` (Enter resumes). Publishers use the QoS recorded in the bag.
info
    Topics, types, counts, QoS, duration, start/end, storage.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import queue
import re
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Iterable, Sequence

from . import bagio
from .bagio import BagError, BagReader, BagWriter, absolute_topic

#: Subscription depth of the recorder: bursts up to this many messages per topic are
#: absorbed while the executor catches up.
DEFAULT_DEPTH = 2000


# ------------------------------------------------------------------- helpers
def recorder_command(output: str | os.PathLike, topics: Sequence[str] | None = None,
                     extra_args: Sequence[str] = ()) -> list[str]:
    """argv that runs the recorder as its own process (for the launcher / tests).

    Stop it with SIGINT or SIGTERM: it drains, closes the bag and exits 0.
    """
    argv = [sys.executable, "-m", "ballbot_bringup.bag", "record", "-o", str(output)]
    if topics:
        argv += ["--topics", *topics]
    return argv + list(extra_args)


def message_class(msgtype: str):
    """The rclpy message class of 'pkg/msg/Name' (BagError if it is not installed)."""
    pkg, ns, name = bagio.normalize_type(msgtype).split("/")
    try:
        module = importlib.import_module(f"{pkg}.{ns}")
        return getattr(module, name)
    except (ImportError, AttributeError) as exc:
        raise BagError(f"message type {pkg}/{ns}/{name} is not installed here "
                       f"(cannot import {pkg}.{ns}.{name}: {exc}); build/source the "
                       f"package that defines it") from None


def _qos_from_endpoints(infos) -> list:
    """rosbags Qos records of the publishers' offered profiles."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
    out = []
    for info in infos:
        q = info.qos_profile
        out.append(bagio.make_qos(
            reliable=q.reliability != ReliabilityPolicy.BEST_EFFORT,
            transient_local=q.durability == DurabilityPolicy.TRANSIENT_LOCAL,
            depth=max(int(q.depth or 0), 0),
            keep_all=q.history == HistoryPolicy.KEEP_ALL))
    return out


def _rclpy_qos(profiles, depth: int, for_publisher: bool):
    """An rclpy QoSProfile compatible with (recorder) or like (player) the profiles."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    reliable = bagio.qos_is_reliable(profiles)
    latched = bagio.qos_is_transient_local(profiles)
    if for_publisher and latched:
        # a latched topic keeps what its original publisher kept (e.g. the last map)
        depth = max([p.depth for p in profiles] + [1])
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def _hidden(topic: str) -> bool:
    return any(part.startswith("_") for part in topic.split("/") if part)


def _init_context(context, args=None):
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    if context is not None:
        return context, False
    ctx = rclpy.Context()
    rclpy.init(args=args, context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    return ctx, True


# ------------------------------------------------------------------ recorder
class Recorder:
    """Records topics to a rosbag2 directory; usable in-process and by the CLI.

    >>> rec = Recorder("out/bag", topics=["ballbot_state"]).start()
    >>> ...
    >>> counts = rec.stop()   # drains, closes; {topic: messages written}

    ``context``: an initialized rclpy Context to live in (default: its own). The
    recorder runs its own node and executor thread in it.
    """

    def __init__(self, output: str | os.PathLike, topics: Iterable[str] | None = None, *,
                 exclude: Iterable[str] = (), include_hidden: bool = False,
                 include_system: bool = False, depth: int = DEFAULT_DEPTH,
                 rediscover_period: float = 0.25, context=None,
                 node_name: str = "ballbot_recorder", log=None):
        self.output = Path(output)
        self.topics = [absolute_topic(t) for t in topics] if topics else None
        self.exclude = [re.compile(p) for p in exclude]
        self.include_hidden = include_hidden
        self.include_system = include_system
        self.depth = int(depth)
        self.rediscover_period = rediscover_period
        self.node_name = node_name
        self.log = log or (lambda text: print(text, flush=True))
        self._context_arg = context
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._subs: dict[str, object] = {}
        self._received = 0
        self._recv_lock = threading.Lock()
        self._stop = threading.Event()
        self._writer: BagWriter | None = None
        self._writer_error: BaseException | None = None
        self.counts: dict[str, int] = {}
        self.types: dict[str, str] = {}
        self.started_ns = 0
        self.stopped = False

    # --------------------------------------------------------------- control
    def start(self) -> "Recorder":
        from ballbot_common.executor import make_executor
        self._writer = BagWriter(self.output)  # refuses an existing directory
        self._context, self._own_context = _init_context(self._context_arg)
        import rclpy
        self.node = rclpy.create_node(self.node_name, context=self._context,
                                      start_parameter_services=False)
        self._executor = make_executor(context=self._context)
        self._executor.add_node(self.node)
        self.started_ns = time.time_ns()
        self._discover()
        self._timer = self.node.create_timer(self.rediscover_period, self._discover)
        self._write_thread = threading.Thread(target=self._write_loop, name="bag-writer",
                                              daemon=True)
        self._write_thread.start()
        self._spin_thread = threading.Thread(target=self._spin, name="bag-spin", daemon=True)
        self._spin_thread.start()
        return self

    def _spin(self) -> None:
        try:
            while not self._stop.is_set() and self._context.ok():
                self._executor.spin_once(timeout_sec=0.05)
            # drain: keep taking what DDS already holds until nothing new arrives
            self.node.destroy_timer(self._timer)
            deadline = time.monotonic() + 5.0
            quiet_since = time.monotonic()
            last = self._received
            while self._context.ok() and time.monotonic() < deadline:
                self._executor.spin_once(timeout_sec=0.02)
                if self._received != last:
                    last = self._received
                    quiet_since = time.monotonic()
                elif time.monotonic() - quiet_since > 0.25:
                    break
        except Exception as exc:  # context shut down under us
            if self._context.ok():
                self.log(f"bag record: executor stopped: {exc}")

    def stop(self) -> dict[str, int]:
        """Stop subscribing (after draining), close the bag; returns counts per topic."""
        if self.stopped:
            return self.counts
        self.stopped = True
        self._stop.set()
        # the drain ends within ~5 s; should the spin thread ever hang in rclpy, the bag
        # must still be closed (metadata written) with everything received so far
        self._spin_thread.join(timeout=15.0)
        if self._spin_thread.is_alive():
            self.log("bag record: the subscriber thread did not stop; closing the bag anyway")
        backlog = self._queue.qsize()
        if backlog > 1000:   # the graph outran the writer: say why the stop takes a while
            self.log(f"bag record: writing the last {backlog} received messages")
        self._queue.put(None)
        self._write_thread.join()
        try:
            self._executor.remove_node(self.node)
            self.node.destroy_node()
            self._executor.shutdown(timeout_sec=1.0)
        except Exception:
            pass
        if self._own_context:
            self._context.try_shutdown()
        if self._writer_error is not None:
            raise BagError(f"writing {self.output} failed: {self._writer_error}")
        return self.counts

    def __enter__(self) -> "Recorder":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def received(self) -> int:
        return self._received

    def subscribed(self) -> list[str]:
        return sorted(self._subs)

    # ------------------------------------------------------------- discovery
    def _wanted(self, topic: str) -> bool:
        if self.topics is not None:
            return topic in self.topics
        if not self.include_hidden and _hidden(topic):
            return False
        if not self.include_system and topic in bagio.SYSTEM_TOPICS:
            return False
        return not any(p.search(topic) for p in self.exclude)

    def _discover(self) -> None:
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self._subs or not self._wanted(topic):
                continue
            pubs = [p for p in self.node.get_publishers_info_by_topic(topic)
                    if p.node_name != self.node_name]
            if not pubs:
                continue  # wait for a publisher: its QoS decides ours
            msgtype = types[0]
            if len(types) > 1:
                self.log(f"bag record: {topic} has several types {types}; recording {msgtype}")
            try:
                cls = message_class(msgtype)
            except BagError as exc:
                self.log(f"bag record: skipping {topic}: {exc}")
                self._subs[topic] = None
                continue
            offered = _qos_from_endpoints(pubs)
            qos = _rclpy_qos(offered, self.depth, for_publisher=False)
            # the writer learns of the topic before its first message
            self._queue.put(("topic", topic, msgtype, offered))
            self._subs[topic] = self.node.create_subscription(
                cls, topic, self._make_callback(topic), qos, raw=True)
            self.log(f"bag record: recording {topic} [{msgtype}]"
                     f" ({'reliable' if bagio.qos_is_reliable(offered) else 'best_effort'}"
                     f"{', transient_local' if bagio.qos_is_transient_local(offered) else ''})")

    def _make_callback(self, topic: str):
        put = self._queue.put

        def callback(data: bytes, info) -> None:
            stamp = info.get("received_timestamp", 0) if isinstance(info, dict) else 0
            put(("msg", topic, stamp or time.time_ns(), data))
            with self._recv_lock:
                self._received += 1

        return callback  # two arguments: rclpy passes the message info (receive time)

    # ---------------------------------------------------------------- writer
    def _write_loop(self) -> None:
        writer = self._writer
        assert writer is not None
        try:
            while True:
                item = self._queue.get()
                if item is None:
                    break
                if item[0] == "msg":
                    _, topic, stamp, data = item
                    writer.write(topic, stamp, data)
                else:
                    _, topic, msgtype, offered = item
                    writer.add_topic(topic, msgtype, offered)
                    self.types[topic] = bagio.normalize_type(msgtype)
        except BaseException as exc:  # keep draining so no callback ever blocks
            self._writer_error = exc
            while self._queue.get() is not None:
                pass
        finally:
            try:
                writer.close()
            except BaseException as exc:
                self._writer_error = self._writer_error or exc
            self.counts = dict(writer.counts)


def record_bag(output, topics=None, **kwargs) -> Recorder:
    """Start recording in-process; call ``.stop()`` (or use ``with``) to close the bag."""
    return Recorder(output, topics, **kwargs).start()


def cmd_record(args: argparse.Namespace) -> int:
    stop = threading.Event()
    got: list[str] = []

    def on_signal(signum, frame):
        got.append(signal.Signals(signum).name)
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        rec = Recorder(args.output, args.topics, exclude=args.exclude,
                       include_hidden=args.include_hidden,
                       include_system=args.include_system, depth=args.depth).start()
    except BagError as exc:
        print(f"ballbot bag record: {exc}", file=sys.stderr)
        return 1
    what = ", ".join(rec.topics) if rec.topics else "all topics"
    print(f"bag record: writing {args.output} ({what}); Ctrl-C stops", flush=True)
    t0 = time.monotonic()
    while not stop.wait(0.1):
        if args.duration and time.monotonic() - t0 >= args.duration:
            break
    try:
        counts = rec.stop()
    except BagError as exc:
        print(f"ballbot bag record: {exc}", file=sys.stderr)
        return 1
    total = sum(counts.values())
    why = f" on {got[0]}" if got else ""
    print(f"bag record: stopped{why}; {total} messages on {len(counts)} topics in "
          f"{args.output}", flush=True)
    for topic in sorted(counts):
        print(f"  {topic:<40} {rec.types.get(topic, ''):<40} {counts[topic]:>8}")
    if args.summary_json:
        Path(args.summary_json).write_text(json.dumps(
            {"bag": str(args.output), "counts": counts, "types": rec.types}, indent=1))
    if rec.topics:
        missing = [t for t in rec.topics if t not in counts]
        if missing:
            print(f"bag record: never saw a publisher on: {', '.join(missing)}", flush=True)
    return 0


# -------------------------------------------------------------------- player
class Player:
    """Republish a bag with its original timing (scaled by ``rate``).

    ``clock_hz`` > 0 also publishes rosgraph_msgs/Clock on ``/clock`` from bag time (and
    the bag's own ``/clock`` is then not replayed). ``run()`` blocks until the end (or
    ``stop()``); it returns the number of messages published.
    """

    def __init__(self, bag: str | os.PathLike, topics: Iterable[str] | None = None, *,
                 rate: float = 1.0, loop: bool = False, clock_hz: float = 0.0,
                 start_paused: bool = False, delay: float = 0.0,
                 wait_for_subscribers: float = 0.0, context=None,
                 node_name: str = "ballbot_player", log=None):
        if not rate > 0:
            raise BagError(f"--rate must be > 0, got {rate}")
        self.reader = BagReader(bag)
        self.info = self.reader.info()
        self.rate = float(rate)
        self.loop = loop
        self.clock_hz = float(clock_hz)
        self.delay = delay
        self.wait_for_subscribers = wait_for_subscribers
        self.log = log or (lambda text: print(text, flush=True))
        self._resume = threading.Event()
        if not start_paused:
            self._resume.set()
        self._stop = threading.Event()
        available = {t.name: t for t in self.info.topics}
        if topics:
            wanted = [absolute_topic(t) for t in topics]
            missing = [t for t in wanted if t not in available]
            if missing:
                raise BagError(f"topics not in the bag: {', '.join(missing)} "
                               f"(the bag has: {', '.join(sorted(available)) or 'none'})")
        else:
            wanted = sorted(available)
        if self.clock_hz > 0 and "/clock" in wanted:
            self.log("bag play: --clock given: the bag's own /clock is not replayed")
            wanted.remove("/clock")
        self.topics = wanted
        # resolve every type before touching ROS: unknown type -> clear error
        self.classes = {t: message_class(available[t].msgtype) for t in wanted}
        self.context, self._own_context = _init_context(context)
        import rclpy
        self.node = rclpy.create_node(node_name, context=self.context,
                                      start_parameter_services=False)
        self.publishers = {
            t: self.node.create_publisher(
                self.classes[t], t, _rclpy_qos(available[t].qos, 1000, for_publisher=True))
            for t in wanted}
        self.clock_pub = None
        if self.clock_hz > 0:
            from rclpy.qos import QoSProfile
            from rosgraph_msgs.msg import Clock
            self._clock_cls = Clock
            self.clock_pub = self.node.create_publisher(Clock, "/clock", QoSProfile(depth=10))
        self.published = 0
        self.max_late_s = 0.0  # worst lateness of a publish against its schedule

    # --------------------------------------------------------------- control
    def pause(self) -> None:
        self._resume.clear()

    def resume(self) -> None:
        self._resume.set()

    def stop(self) -> None:
        self._stop.set()
        self._resume.set()

    def close(self) -> None:
        from rclpy.duration import Duration
        for pub in self.publishers.values():  # deliver the tail before the node goes
            try:
                pub.wait_for_all_acked(Duration(seconds=2.0))
            except Exception:
                pass
        try:
            self.node.destroy_node()
        except Exception:
            pass
        self.reader.close()
        if self._own_context:
            self.context.try_shutdown()

    # ------------------------------------------------------------------ run
    def _prefetch(self, out: queue.Queue) -> None:
        try:
            for topic, _type, t, data in self.reader.raw_messages(self.topics):
                if self._stop.is_set():
                    break
                out.put((t, topic, bytes(data)))
        finally:
            out.put(None)

    def _wait_ready(self) -> None:
        if self.wait_for_subscribers > 0:
            deadline = time.monotonic() + self.wait_for_subscribers
            while time.monotonic() < deadline and not self._stop.is_set():
                if all(p.get_subscription_count() > 0 for p in self.publishers.values()):
                    break
                time.sleep(0.01)
            lonely = [t for t, p in self.publishers.items() if p.get_subscription_count() == 0]
            if lonely:
                self.log(f"bag play: no subscriber yet on: {', '.join(lonely)}")
        if self.delay > 0:
            self._stop.wait(self.delay)
        if not self._resume.is_set():
            self.log("bag play: paused")
            self._resume.wait()

    def _sleep_until(self, target: float) -> bool:
        """Sleep to a monotonic target; False if stopped. Pausing shifts the schedule."""
        while True:
            if self._stop.is_set():
                return False
            if not self._resume.is_set():
                paused_at = time.monotonic()
                self._resume.wait()
                self._shift += time.monotonic() - paused_at
                target += time.monotonic() - paused_at
            remaining = target - time.monotonic()
            if remaining <= 0:
                return True
            time.sleep(min(remaining, 0.05))  # wake-ups overshoot by ~0.1 ms, no more

    def run(self, realtime: bool = False) -> int:
        import gc
        sys.setswitchinterval(0.0005)  # the prefetch thread must not hold the GIL long
        self._wait_ready()
        if realtime:
            self._realtime()
        # no collector pauses mid-schedule: the loop makes no reference cycles
        gc_was_enabled = gc.isenabled()
        gc.disable()
        try:
            return self._run()
        finally:
            if gc_was_enabled:
                gc.enable()

    def _realtime(self) -> None:
        """Round-robin real-time priority for the publishing thread (it sleeps between
        messages), so a busy machine does not delay wake-ups; needs CAP_SYS_NICE."""
        try:
            os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(10))
        except (AttributeError, OSError) as exc:
            self.log(f"bag play: --realtime not available here ({exc}); normal priority")

    def _run(self) -> int:
        t_bag0 = self.info.start_ns
        clock_period = 1.0 / self.clock_hz if self.clock_hz > 0 else None
        first = True
        while first or (self.loop and not self._stop.is_set()):
            first = False
            feed: queue.Queue = queue.Queue(maxsize=20000)
            threading.Thread(target=self._prefetch, args=(feed,), daemon=True).start()
            self._shift = 0.0
            published_before = self.published
            start = time.monotonic() + 0.02
            next_clock = start
            while not self._stop.is_set():
                item = feed.get()
                if item is None:
                    break
                t, topic, data = item
                target = start + (t - t_bag0) / 1e9 / self.rate
                while clock_period is not None and next_clock <= target:
                    if not self._sleep_until(next_clock + self._shift):
                        break
                    self._publish_clock(start + self._shift, t_bag0)
                    next_clock += clock_period
                if not self._sleep_until(target + self._shift):
                    break
                self.max_late_s = max(self.max_late_s,
                                      time.monotonic() - (target + self._shift))
                self.publishers[topic].publish(data)
                self.published += 1
            if self._stop.is_set() or self.published == published_before:
                break  # stopped, or nothing to play (an empty selection never loops)
        return self.published

    def _publish_clock(self, start: float, t_bag0: int) -> None:
        elapsed = (time.monotonic() - start) * self.rate
        ns = t_bag0 + int(elapsed * 1e9)
        msg = self._clock_cls()
        msg.clock.sec, msg.clock.nanosec = divmod(ns, 1_000_000_000)
        self.clock_pub.publish(msg)


def cmd_play(args: argparse.Namespace) -> int:
    try:
        player = Player(args.bag, args.topics, rate=args.rate, loop=args.loop,
                        clock_hz=args.clock, start_paused=args.start_paused,
                        delay=args.delay, wait_for_subscribers=args.wait_for_subscribers)
    except BagError as exc:
        print(f"ballbot bag play: {exc}", file=sys.stderr)
        return 1

    def on_signal(signum, frame):
        player.stop()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    if args.start_paused:
        def wait_enter():
            print("bag play: paused; press Enter to start", flush=True)
            try:
                sys.stdin.readline()
            except Exception:
                pass
            player.resume()
        threading.Thread(target=wait_enter, daemon=True).start()
    info = player.info
    print(f"bag play: {args.bag}: {len(player.topics)} topics, {info.duration_s:.2f} s at "
          f"rate {args.rate:g}{' (loop)' if args.loop else ''}", flush=True)
    try:
        n = player.run(realtime=args.realtime)
    finally:
        player.close()
    print(f"bag play: published {n} messages (worst lateness against the schedule "
          f"{player.max_late_s * 1e3:.2f} ms)", flush=True)
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    try:
        info = bagio.bag_info(args.bag)
    except BagError as exc:
        print(f"ballbot bag info: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps({
            "path": str(info.path), "storage": info.storage, "version": info.version,
            "start_ns": info.start_ns, "end_ns": info.end_ns, "duration_s": info.duration_s,
            "message_count": info.message_count,
            "topics": [{"name": t.name, "type": t.msgtype, "count": t.count}
                       for t in info.topics]}, indent=1))
    else:
        print(info.format())
    return 0


# ---------------------------------------------------------------------- CLI
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ballbot bag", description="rosbag2 (MCAP storage) record, replay and summary.")
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)

    p = sub.add_parser("record", help="record topics to a new rosbag2 directory",
                       description="Record all topics (default) or --topics to a new "
                                   "rosbag2 directory with MCAP storage. SIGINT/SIGTERM "
                                   "stop cleanly (nothing already received is lost).")
    p.add_argument("-o", "--output", required=True, help="bag directory (must not exist)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC",
                   help="record only these (relative names get a leading /)")
    p.add_argument("--duration", type=float, default=0.0, help="s; stop after (0: until signal)")
    p.add_argument("--exclude", action="append", default=[], metavar="REGEX",
                   help="leave out topics matching (repeatable; with recording all)")
    p.add_argument("--include-hidden", action="store_true",
                   help="also hidden topics (e.g. action internals)")
    p.add_argument("--include-system", action="store_true",
                   help="also /rosout and /parameter_events")
    p.add_argument("--depth", type=int, default=DEFAULT_DEPTH,
                   help=f"subscription queue depth (default {DEFAULT_DEPTH})")
    p.add_argument("--summary-json", metavar="FILE", help="also write the counts as JSON")
    p.set_defaults(func=cmd_record)

    p = sub.add_parser("play", help="republish a bag with its original timing",
                       description="Republish a bag's messages with their original "
                                   "inter-message timing.")
    p.add_argument("bag")
    p.add_argument("--rate", type=float, default=1.0, help="speed factor (default 1)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="replay only these")
    p.add_argument("--clock", type=float, nargs="?", const=100.0, default=0.0, metavar="HZ",
                   help="publish /clock from bag time at HZ (default 100 when given)")
    p.add_argument("--loop", action="store_true", help="repeat until stopped")
    p.add_argument("--start-paused", action="store_true", help="wait for Enter to start")
    p.add_argument("--delay", type=float, default=0.3,
                   help="s between creating the publishers and the first message "
                        "(discovery; default 0.3)")
    p.add_argument("--realtime", action="store_true",
                   help="publish from a SCHED_RR thread (tight timing on a busy machine; "
                        "needs CAP_SYS_NICE, else a warning)")
    p.add_argument("--wait-for-subscribers", type=float, default=0.0, metavar="S",
                   help="first wait up to S s until every topic has a subscriber")
    p.set_defaults(func=cmd_play)

    p = sub.add_parser("info", help="topics, types, counts, duration of a bag")
    p.add_argument("bag")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=cmd_info)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
