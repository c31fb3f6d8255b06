"""One ROS 2 node on a Zenoh session, the way rmw_zenoh makes one (see :mod:`.rmw_zenoh`).

:class:`RosNode` declares the node's ``NN`` liveliness token; each :meth:`RosNode.publisher`
declares a Zenoh publisher on the topic's key expression plus an ``MP`` token, and stamps
every sample with the attachment (sequence number, source time, GID); each
:meth:`RosNode.subscription` declares a Zenoh subscriber plus an ``MS`` token and decodes CDR.
A ``TRANSIENT_LOCAL`` publisher is a Zenoh *advanced publisher* with a cache of ``depth``
samples and publisher detection, as rmw_zenoh declares it, so that late-joining ROS
subscriptions (``robot_state_publisher``, RViz) get the last sample.

Example::

    node = RosNode(session, domain_id=0, namespace="/rollerctl", name="roller_grasper")
    pub = node.publisher("/joint_states", types.JOINT_STATE)
    pub.put(msg)
    node.close()
"""

from __future__ import annotations

import itertools
import logging
import threading
from collections.abc import Callable
from typing import Any

import zenoh
import zenoh.ext

from rollerctl.messages import RejectCounter
from rollerctl.ros import rmw_zenoh as rz
from rollerctl.ros import types

__all__ = ["HEARTBEAT_PERIOD_S", "RosCallback", "RosNode", "RosPublisher", "RosSubscription"]

log = logging.getLogger(__name__)

HEARTBEAT_PERIOD_S = 0.5  # rmw_zenoh's sample-miss heartbeat of RELIABLE + TRANSIENT_LOCAL


class RosPublisher:
    """A ROS 2 publisher: CDR payload, rmw_zenoh attachment, ``MP`` liveliness token."""

    def __init__(
        self, session: zenoh.Session, endpoint: rz.Endpoint, domain_id: int, token: str
    ) -> None:
        self.endpoint = endpoint
        self.keyexpr = endpoint.keyexpr(domain_id)
        self.token_key = token
        self.gid = rz.gid_of(token)
        self.sent = 0
        self._sequencer = rz.Sequencer(self.gid)
        qos = endpoint.qos
        reliable = qos.reliability == rz.RELIABLE
        reliability = zenoh.Reliability.RELIABLE if reliable else zenoh.Reliability.BEST_EFFORT
        if qos.durability == rz.TRANSIENT_LOCAL:
            miss = zenoh.ext.MissDetectionConfig(
                heartbeat=None, sporadic_heartbeat=HEARTBEAT_PERIOD_S
            )
            self._publisher: Any = zenoh.ext.declare_advanced_publisher(
                session,
                self.keyexpr,
                reliability=reliability,
                cache=zenoh.ext.CacheConfig(max_samples=qos.depth),
                publisher_detection=True,
                sample_miss_detection=miss if reliable else None,
            )
        else:
            self._publisher = session.declare_publisher(self.keyexpr, reliability=reliability)
        self._token = session.liveliness().declare_token(token)

    def put(self, msg: Any) -> None:
        """Encode ``msg`` (of the endpoint's type) as CDR and send it with its attachment."""
        payload = types.encode(msg, self.endpoint.type_name)
        self._publisher.put(payload, attachment=self._sequencer.next())
        self.sent += 1

    def undeclare(self) -> None:
        """Withdraw the token, then the publisher."""
        self._token.undeclare()
        self._publisher.undeclare()


RosCallback = Callable[[Any, "rz.Attachment | None"], None]


class RosSubscription:
    """A ROS 2 subscription: decodes CDR and the attachment, ``MS`` liveliness token.

    The callback gets ``(message, attachment or None)``. Payloads that do not decode are
    counted in ``rejects`` (reason ``bad_cdr``) and dropped; samples without a valid
    attachment are delivered and counted in :attr:`without_attachment`.
    """

    def __init__(
        self,
        session: zenoh.Session,
        endpoint: rz.Endpoint,
        domain_id: int,
        token: str,
        callback: RosCallback,
        rejects: RejectCounter,
    ) -> None:
        self.endpoint = endpoint
        self.keyexpr = endpoint.keyexpr(domain_id)
        self.token_key = token
        self.received = 0
        self.without_attachment = 0
        self._callback = callback
        self._rejects = rejects
        self._subscriber = session.declare_subscriber(self.keyexpr, self._on_sample)
        self._token = session.liveliness().declare_token(token)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.PUT:
            return
        try:
            msg = types.decode(sample.payload.to_bytes(), self.endpoint.type_name)
        except Exception as error:  # rosbags raises assorted errors on bad CDR
            self._rejects.reject("bad_cdr", repr(error), self.endpoint.topic)
            return
        attachment = None
        if sample.attachment is not None:
            try:
                attachment = rz.Attachment.decode(sample.attachment)
            except rz.RosNameError:
                attachment = None
        if attachment is None:
            self.without_attachment += 1
        self.received += 1
        self._callback(msg, attachment)

    def undeclare(self) -> None:
        """Withdraw the token, then the subscriber."""
        self._token.undeclare()
        self._subscriber.undeclare()


class RosNode:
    """A ROS 2 node's presence in the graph: its ``NN`` token and its endpoints.

    Args:
        session: An open Zenoh session (the node does not close it).
        domain_id: ``ROS_DOMAIN_ID``.
        namespace: The node's namespace, e.g. ``/rollerctl``; relative topics resolve in it.
        name: The node's name.
        rejects: Counter of undecodable ROS payloads (a new one if not given).
    """

    def __init__(
        self,
        session: zenoh.Session,
        domain_id: int,
        namespace: str,
        name: str,
        rejects: RejectCounter | None = None,
    ) -> None:
        self.session = session
        self.domain_id = domain_id
        self.namespace = rz.check_namespace(namespace)
        self.name = rz.check_name(name)
        self.session_id = str(session.info.zid())
        self.node_id = 0  # the first node of its context, as rmw_zenoh counts
        self.rejects = rejects if rejects is not None else RejectCounter()
        self.token_key = rz.node_token(domain_id, self.session_id, self.node_id, namespace, name)
        self._entity_ids = itertools.count(1)
        self._lock = threading.Lock()
        self._endpoints: list[RosPublisher | RosSubscription] = []
        self._token: zenoh.LivelinessToken | None = session.liveliness().declare_token(
            self.token_key
        )

    def _endpoint(
        self, kind: str, topic: str, type_name: str, qos: rz.QoS
    ) -> tuple[rz.Endpoint, str]:
        name = rz.fully_qualified(self.namespace, topic)
        endpoint = rz.Endpoint(kind, name, type_name, types.type_hash(type_name), qos)
        with self._lock:
            entity_id = next(self._entity_ids)
        token = endpoint.token(
            self.domain_id, self.session_id, self.node_id, entity_id, self.namespace, self.name
        )
        return endpoint, token

    def publisher(self, topic: str, type_name: str, qos: rz.QoS = rz.SENSOR_QOS) -> RosPublisher:
        """Declare a publisher on ``topic`` (relative to the namespace unless absolute)."""
        endpoint, token = self._endpoint(rz.PUBLISHER, topic, type_name, qos)
        pub = RosPublisher(self.session, endpoint, self.domain_id, token)
        self._endpoints.append(pub)
        return pub

    def subscription(
        self,
        topic: str,
        type_name: str,
        callback: RosCallback,
        qos: rz.QoS = rz.SENSOR_QOS,
    ) -> RosSubscription:
        """Declare a subscription on ``topic``; ``callback(msg, attachment)`` must not block."""
        endpoint, token = self._endpoint(rz.SUBSCRIPTION, topic, type_name, qos)
        sub = RosSubscription(self.session, endpoint, self.domain_id, token, callback, self.rejects)
        self._endpoints.append(sub)
        return sub

    def close(self) -> None:
        """Undeclare every endpoint, then the node's token (idempotent)."""
        for entity in reversed(self._endpoints):
            try:
                entity.undeclare()
            except Exception as error:
                log.debug("ignored while closing: %r", error)
        self._endpoints.clear()
        if self._token is not None:
            try:
                self._token.undeclare()
            except Exception as error:
                log.debug("ignored while closing: %r", error)
            self._token = None
