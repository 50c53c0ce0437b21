"""The planner's view of an episode on ROS topics, for ``rostopic echo``, ``rosbag record`` and
rqt: an ``EpisodeObserver`` (``rospomdp.execution.loop``) that publishes what the loop sees.

Topics (all ``std_msgs/String`` holding one JSON object; ``episode`` names the run and ``seq``
numbers the messages of all four topics in the order they were published, since a subscriber
gets each topic on its own connection and cannot tell the order across topics otherwise):

* ``/rospomdp/belief`` (latched): before each decision and at the end, ``{"t", "episode",
  "marginals": {ground fluent: P(true)}, "goal_probability"}``;
* ``/rospomdp/action`` (latched): the action chosen for step ``t``, before it runs;
* ``/rospomdp/observation``: each executed step as the episode log records it (action,
  observation, status, reward, duration, detail, the belief summary);
* ``/rospomdp/events``: every other log record: the header, monitoring and fault events
  (``retry``, ``belief_reseeded``, ``sent`` ...) and the end with its totals.

Why JSON in ``std_msgs/String``: every ROS tool shows it with nothing built or installed on the
viewing machine (a type generated at run time, like the skills' ``.srv``, would leave
``rostopic echo`` without the class), the payload is the episode log's own schema, and the
fluent names vary by model, which a fixed message type cannot name.

Planner side only, imported when publishing is asked for (``--ros-topics``): the planner is
otherwise no ROS node, and rospy loads only then.
"""

from __future__ import annotations

import json
import logging
import time
from typing import Any

from rospomdp.errors import RospomdpError

log = logging.getLogger(__name__)

NAMESPACE = "/rospomdp"
TOPICS = ("belief", "action", "observation", "events")
#: latched topics: a late ``rostopic echo`` still gets the last belief and action
LATCHED = ("belief", "action")


class TopicError(RospomdpError):
    """The topics cannot be published (no rospy, no ROS master)."""


class TopicPublisher:
    """Publishes an episode on ``/rospomdp/*``; ``with`` starts a ROS node if the process has
    none (anonymous ``rospomdp_planner``) and ends it on exit."""

    def __init__(
        self,
        namespace: str = NAMESPACE,
        master_wait: float = 10.0,
        subscriber_wait: float = 3.0,
    ):
        self.namespace = namespace.rstrip("/")
        self.master_wait = master_wait
        self.subscriber_wait = subscriber_wait
        self.episode: str | None = None
        self._pubs: dict[str, Any] = {}
        self._own_node = False
        self._msg: Any = None
        self._seq = 0

    # ---- lifetime --------------------------------------------------------------------------
    def start(self) -> TopicPublisher:
        try:
            import rosgraph
            import rospy
            from std_msgs.msg import String
        except ImportError as e:
            raise TopicError(
                f"publishing on ROS topics needs rospy and std_msgs ({e}); on Debian "
                "run scripts/setup.sh (python3-rospy)"
            ) from None
        if not rospy.core.is_initialized():
            uri = rosgraph.get_master_uri()
            deadline = time.monotonic() + self.master_wait
            while not rosgraph.is_master_online(master_uri=uri):  # init_node would block
                if time.monotonic() > deadline:
                    raise TopicError(
                        f"no ROS master at {uri} after {self.master_wait:g} s "
                        "(set ROS_MASTER_URI, or start roscore)"
                    )
                time.sleep(0.05)
            root = logging.getLogger()
            level, handlers = root.level, list(root.handlers)
            rospy.init_node("rospomdp_planner", anonymous=True, disable_signals=True)
            root.setLevel(level)  # init_node points the root logger at $ROS_HOME/log
            root.handlers[:] = handlers
            self._own_node = True
        self._msg = String
        for name in TOPICS:
            self._pubs[name] = rospy.Publisher(
                self.topic(name), String, queue_size=100, latch=name in LATCHED
            )
        self._wait_for_subscribers()
        log.info("publishing the episode on %s/{%s}", self.namespace, ",".join(TOPICS))
        return self

    def topic(self, name: str) -> str:
        return f"{self.namespace}/{name}"

    def _wait_for_subscribers(self) -> None:
        """Give subscribers already waiting (a running ``rosbag record``) time to connect, so
        they see the episode from its first message; bounded by ``subscriber_wait``."""
        import rosgraph

        try:
            _, subs, _ = rosgraph.Master("/rospomdp_planner").getSystemState()
        except Exception as e:  # the master went away: publishing will say so
            log.warning("cannot list the subscribers: %s", e)
            return
        want = {t: len(nodes) for t, nodes in subs}
        deadline = time.monotonic() + self.subscriber_wait
        for name, pub in self._pubs.items():
            n = want.get(self.topic(name), 0)
            while pub.get_num_connections() < n and time.monotonic() < deadline:
                time.sleep(0.02)

    def close(self) -> None:
        """Let the queued messages go out (bounded), then end the node if this started it."""
        deadline = time.monotonic() + 3.0
        for pub in self._pubs.values():
            for conn in list(getattr(pub.impl, "connections", ())):
                while getattr(conn, "_queue", None) and time.monotonic() < deadline:
                    time.sleep(0.02)
        if self._own_node:
            import rospy

            rospy.signal_shutdown("episode published")
        self._pubs.clear()

    def __enter__(self) -> TopicPublisher:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- EpisodeObserver --------------------------------------------------------------------
    def on_record(self, record: dict[str, Any]) -> None:
        kind = record.get("type")
        if kind == "header":
            self.episode = record.get("episode")
        self._send("observation" if kind == "step" else "events", record)

    def on_belief(self, t: int, marginals: dict[str, float], goal: float | None) -> None:
        self._send("belief", {"t": t, "marginals": marginals, "goal_probability": goal})

    def on_action(self, t: int, action: str) -> None:
        self._send("action", {"t": t, "action": action})

    def _send(self, name: str, payload: dict[str, Any]) -> None:
        pub = self._pubs.get(name)
        if pub is None:
            return
        self._seq += 1
        body = {"episode": self.episode, "seq": self._seq, **payload}
        try:
            pub.publish(self._msg(data=json.dumps(body, sort_keys=True, default=str)))
        except Exception as e:  # a lost ROS connection must not stop the robot's episode
            log.warning("cannot publish on %s: %s", self.topic(name), e)
