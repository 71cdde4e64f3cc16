"""bringup's transition requests (gridnav_bringup.lifecycle) when an answer is lost on the way.

Fast DDS may drop a service's first reply (sent before the server matched the client's reply
reader), which a CI run showed once: the bridge was configured and bringup, told nothing, gave up
after 30 s. The clients here are stand-ins that lose chosen replies, since the loss cannot be
provoked on demand with real DDS; the futures and messages are rclpy's own."""

import pytest

pytest.importorskip("rclpy")

from lifecycle_msgs.msg import State  # noqa: E402
from lifecycle_msgs.srv import ChangeState, GetState  # noqa: E402
from rclpy.task import Future  # noqa: E402

from gridnav_bringup import lifecycle  # noqa: E402


class ManagedNode:
    """A lifecycle state machine whose replies can be lost (made, never told) or whose requests can be
    lost (never seen)."""

    MOVES = {("unconfigured", "configure"): "inactive", ("inactive", "activate"): "active",
             ("active", "deactivate"): "inactive"}
    IDS = {"unconfigured": State.PRIMARY_STATE_UNCONFIGURED, "inactive": State.PRIMARY_STATE_INACTIVE,
           "active": State.PRIMARY_STATE_ACTIVE}

    def __init__(self, state="unconfigured", lose_replies=0, lose_requests=0):
        self.state, self.lose_replies, self.lose_requests = state, lose_replies, lose_requests
        self.requests = 0

    def change(self, request) -> Future:
        self.requests += 1
        future = Future()
        if self.lose_requests:
            self.lose_requests -= 1
            return future
        goal = self.MOVES.get((self.state, request.transition.label))
        if goal is not None:
            self.state = goal
        if self.lose_replies:
            self.lose_replies -= 1
            return future
        future.set_result(ChangeState.Response(success=goal is not None))
        return future

    def get(self, _request) -> Future:
        future = Future()
        future.set_result(GetState.Response(current_state=State(id=self.IDS[self.state], label=self.state)))
        return future


class Client:
    def __init__(self, call, name):
        self.call_async, self.srv_name = call, name
        self.removed = 0

    def service_is_ready(self):
        return True

    def remove_pending_request(self, _future):
        self.removed += 1


class Clients(lifecycle.Clients):
    def __init__(self, node: ManagedNode):   # noqa: super().__init__ would need a ROS node
        self.change = Client(node.change, "/firebird_bridge/change_state")
        self.get = Client(node.get, "/firebird_bridge/get_state")


class Executor:
    def spin_once(self, timeout_sec):
        pass


@pytest.fixture(autouse=True)
def short_answer_wait(monkeypatch):
    monkeypatch.setattr(lifecycle, "ANSWER_WAIT", 0.05)


def ask(node, transition, timeout=5.0):
    return lifecycle.change_state(Clients(node), Executor(), transition, timeout, lambda: None)


def test_a_transition_answered_is_made_once():
    node = ManagedNode()
    assert ask(node, "configure") is None
    assert (node.state, node.requests) == ("inactive", 1)


def test_a_lost_reply_of_a_made_transition_is_found_in_the_nodes_state_and_not_sent_again():
    node = ManagedNode(lose_replies=1)
    assert ask(node, "configure") is None
    assert (node.state, node.requests) == ("inactive", 1)


def test_a_lost_request_is_sent_again():
    node = ManagedNode(lose_requests=1)
    assert ask(node, "configure") is None
    assert (node.state, node.requests) == ("inactive", 2)


def test_a_request_sent_again_and_refused_because_the_first_was_made_late_counts_as_made():
    """The first request is made late: after the state was asked for (still unconfigured), so the
    request sent again is refused, and the state then says it was made."""
    node = ManagedNode(lose_requests=1)
    ask_state = node.get

    def get_then_make_the_first(request):
        reply = ask_state(request)
        node.state = "inactive"
        return reply
    node.get = get_then_make_the_first
    assert ask(node, "configure") is None
    assert (node.state, node.requests) == ("inactive", 2)


def test_a_refusal_is_raised_and_not_sent_again():
    node = ManagedNode(state="active")
    with pytest.raises(lifecycle.Refused):
        ask(node, "configure")
    assert node.requests == 1


def test_a_node_that_never_answers_is_reported_by_service_within_the_timeout():
    node = ManagedNode(lose_requests=10 ** 6)
    problem = ask(node, "configure", timeout=0.3)
    assert problem == "did not answer /firebird_bridge/change_state within 0.3 s"
    assert node.state == "unconfigured" and node.requests >= 2


def test_what_interrupts_the_wait_is_the_answer():
    node = ManagedNode(lose_requests=10 ** 6)
    assert lifecycle.change_state(Clients(node), Executor(), "configure", 5.0,
                                  lambda: "firebird_bridge exited with status 1") == "firebird_bridge exited with status 1"
