"""Serving act requests: the ROS-free rules of ``policy_node``'s ``~/act`` action and of its context topic.

A request (an ``Act`` goal, or a context message: :data:`ACT_ON_CONTEXT`) goes through these steps before and
after :meth:`drgmm_core.robot.policy.Policy.act`; each refusal is a :class:`~drgmm_core.robot.policy.NoAction`
whose reason is a key of :data:`drgmm_core.robot.policy.REASONS`:

1. **one at a time** (:class:`RequestGate`): while a request executes on the arm (its trajectory sent and its
   motion not ended), every other request is answered ``busy``, plan-only goals included — the node serves one
   request at a time, never queues and never preempts the arm's motion. Without a controller's result (the
   trajectory topic) the motion ends after its duration once the joint states show the arm at rest
   (:meth:`JointStates.at_rest`);
2. **the context** (:func:`pick_context`): a request that carries values is used as given (its stamp is not
   checked: a replayed bag still acts); a request without values takes the latest context received on the context
   topic, which must exist (``no_context``) and be at most ``max_context_age`` seconds old (``stale_context``; its
   age counts from its header stamp, or from its arrival when it is not stamped; 0 = any age). Context names that
   are a permutation of the model's are put in the model's order (:func:`in_model_order`), others are left to the
   policy's own check (``wrong_names``);
3. **the joint state** (:class:`JointStates`, :func:`pick_joint_state`): the latest position and velocity of each
   joint, merged over the ``joint_states`` messages (a robot may publish its arm and gripper apart). A request that
   executes needs the state of every robot joint, at most ``max_joint_state_age`` seconds old
   (``no_joint_state``), whenever it goes to a controller's action, is an ``Act`` goal, or the node has seen joint
   states of every joint (:meth:`JointStates.seen`): the trajectory then starts where the arm is. Any other
   request uses that state when it is fresh and complete, else none (the policy's cached IK seeds: planning with
   no arm);
4. **the controller's answer** (:func:`controller_outcome`): what the ``FollowJointTrajectory`` server did with the
   goal — not there (``controller_unavailable``), refused it (``controller_rejected``), no answer or no result in
   time, aborted, or a non-zero error code (``controller_failed``), canceled (``canceled``), or the motion done.

Times are seconds on the node's clock (ROS time: simulated time under ``use_sim_time``). Nothing here raises on bad
input; importing this module changes nothing global.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from ..errors import DrgmmInputError
from .context import Context
from .policy import MODES, NoAction
from .trajectory import JointState

#: how a controller handled one goal (the node's reading of the action protocol), see :func:`controller_outcome`
CONTROLLER_OUTCOMES = ("succeeded", "unavailable", "rejected", "no_response", "aborted", "canceled", "timeout")
#: an Act goal's modes: the node's own ``mode`` parameter (""), or one of the policy's
GOAL_MODES = ("", *MODES)
#: the stages an Act goal's feedback reports
STAGES = ("planning", "executing")
#: what a context message does (``act_on_context``): ``plan`` (planned and shown, nothing sent to the arm),
#: ``execute`` (one executing request, sent to the arm), ``off`` (it only becomes the latest context)
ACT_ON_CONTEXT = ("plan", "execute", "off")


def act_on_context_choice(value: Any) -> str:
    """The :data:`ACT_ON_CONTEXT` choice a parameter value means. ROS reads an unquoted ``off`` (and ``false``) in
    a params file or a ``-p`` as the boolean false: that is ``off``.

    Parameters
    ----------
    value : Any
        The parameter's value (a string or a boolean).

    Returns
    -------
    str
        One of :data:`ACT_ON_CONTEXT`.

    Raises
    ------
    DrgmmInputError
        Any other value; true (``on``, ``yes``: the old boolean's executing meaning) is not guessed.
    """
    if value is False:
        return "off"
    if isinstance(value, str) and value in ACT_ON_CONTEXT:
        return value
    if value is True:
        raise DrgmmInputError("act_on_context true is not a choice: write execute (every context message moves the "
                              "arm) or plan (it is planned and published, nothing is sent to the arm)")
    raise DrgmmInputError(f"act_on_context must be one of {list(ACT_ON_CONTEXT)}, got {value!r}")


# ============================================================================ the Act action's values
@dataclass(frozen=True)
class ActGoal:
    """One ``drgmm_interfaces/action/Act`` goal.

    Parameters
    ----------
    context : Context
        No values: act on the latest context received (:func:`pick_context`).
    mode : str
        One of :data:`GOAL_MODES` ("" = the node's ``mode``).
    execute : bool
        Send the trajectory to the arm and wait for the motion (False: plan only, nothing is sent).
    """

    context: Context = field(default_factory=lambda: Context(()))
    mode: str = ""
    execute: bool = False


@dataclass(frozen=True)
class ActResult:
    """One Act result: ``acted`` (a trajectory was produced and, when executing, carried out), ``reason`` (a key of
    :data:`drgmm_core.robot.policy.REASONS`, "" when acted), ``message`` (one line), ``rollout_id`` ("" when
    nothing was sent), ``component``, ``trajectory`` (a :class:`~drgmm_core.robot.trajectory.Trajectory` or an
    :class:`~drgmm_core.robot.policy.Action`; None when none was planned) and the controller's
    ``controller_error_code`` / ``controller_error_string`` (0 / "" when nothing was sent to it).

    Attributes
    ----------
    acted : bool
        A trajectory was produced and, when executing, carried out.
    reason : str
        A key of :data:`drgmm_core.robot.policy.REASONS`; "" when acted.
    message : str
        One line.
    rollout_id : str
        "" when nothing was sent.
    component : int
        The GMM component of the trajectory (-1: none).
    trajectory : Trajectory, Action or None
        What was planned (None: nothing).
    controller_error_code : int
        The controller's error code (0 when nothing was sent to it).
    controller_error_string : str
        The controller's error string ("" when nothing was sent to it).
    """

    acted: bool
    reason: str = ""
    message: str = ""
    rollout_id: str = ""
    component: int = -1
    trajectory: Any = None
    controller_error_code: int = 0
    controller_error_string: str = ""


@dataclass(frozen=True)
class ActFeedback:
    """One Act feedback: ``stage`` (one of :data:`STAGES`) and ``progress`` 0..1 of the motion's duration.

    Attributes
    ----------
    stage : str
        One of :data:`STAGES`.
    progress : float
        Fraction 0..1 of the motion's duration.
    """

    stage: str
    progress: float = 0.0


# ============================================================================ one request at a time
class RequestGate:
    """At most one executing request: :meth:`enter` admits a request when none executes, :meth:`leave` frees the
    gate (at once, or when the motion its request left running ends). ``holder`` is the admitted request's token
    (None when free), ``until`` the time the gate frees itself (None: when the holder leaves)."""

    def __init__(self) -> None:
        self.holder: Any = None
        self.since = 0.0
        self.until: float | None = None

    @property
    def busy(self) -> bool:
        """Whether a request holds the gate."""
        return self.holder is not None

    def busy_at(self, now: float) -> bool:
        """Whether a request would be refused ``busy`` at ``now``.

        Parameters
        ----------
        now : float
            The clock's time (s).

        Returns
        -------
        bool
        """
        return self.holder is not None and (self.until is None or now < self.until)

    def enter(self, token: Any, index: int, now: float) -> NoAction | None:
        """Admit request ``index`` (``token`` identifies it, e.g. its goal id): None, or the NoAction ``busy``.

        Parameters
        ----------
        token : Any
            Identifies the request.
        index : int
            Request index of the NoAction.
        now : float
            The clock's time (s).

        Returns
        -------
        NoAction or None
        """
        if self.busy_at(now):
            left = "" if self.until is None else f" (its motion ends in {self.until - now:.2f} s)"
            return NoAction(index, "busy", f"another request ({self.holder}) is executing since "
                            f"{max(0.0, now - self.since):.2f} s{left}; one request at a time",
                            {"executing": str(self.holder)})
        self.holder, self.since, self.until = token, float(now), None
        return None

    def leave(self, token: Any, until: float | None = None) -> None:
        """Free the gate if ``token`` holds it (a token that does not hold it changes nothing); ``until``: only at
        that time (the request ended, the motion it sent runs on: a trajectory topic cannot stop it).

        Parameters
        ----------
        token : Any
            The request leaving.
        until : float, optional
            The time (s) the gate opens (default now).
        """
        if self.holder == token and self.until is None:
            if until is None:
                self.holder = None
            else:
                self.until = float(until)


# ============================================================================ the context
def age(stamp: float, received: float, now: float) -> float:
    """Seconds since ``stamp`` (> 0), else since ``received``; never negative (a stamp ahead of the clock is
    fresh).

    Parameters
    ----------
    stamp : float
        The message's stamp (s; 0: not stamped).
    received : float
        When it was received (s).
    now : float
        The clock's time (s).

    Returns
    -------
    float
        Seconds.
    """
    return max(0.0, float(now) - (float(stamp) if stamp > 0 else float(received)))


def pick_context(requested: Context | None, latest: tuple[Context, float] | None, now: float, max_age: float,
                 index: int) -> Context | NoAction:
    """The context a request acts on.

    Parameters
    ----------
    requested : Context or None
        The request's own context: used as given when it has values.
    latest : (Context, received) or None
        The latest context received on the topic and its arrival time (s).
    now : float
        The node's clock (s).
    max_age : float
        Largest age (s) of the latest context (0 = any age).
    index : int
        Request index (of the NoAction).

    Returns
    -------
    Context or NoAction
        ``no_context`` or ``stale_context``.
    """
    if requested is not None and len(requested):
        return requested
    if latest is None:
        return NoAction(index, "no_context", "the request has no context values and no context was received on "
                        "the context topic yet")
    ctx, received = latest
    a = age(ctx.stamp, received, now)
    if max_age > 0 and a > max_age:
        return NoAction(index, "stale_context", f"the latest context is {a:.3g} s old (max_context_age "
                        f"{max_age:g} s)", {"age": a, "max_age": max_age}, context=np.array(ctx.values))
    return ctx


def in_model_order(ctx: Context, model_names: Sequence[str]) -> tuple[np.ndarray, list[str]]:
    """The context's (values (n,), names) in the model's order when its names are a permutation of
    ``model_names`` (the Context message's contract: the receiver reorders by name), else as they are (the
    policy's check then answers ``wrong_names``, ``wrong_length``...).

    Parameters
    ----------
    ctx : Context
        The received context.
    model_names : sequence of str
        The model's context names.

    Returns
    -------
    values : (n,) array
    names : list of str
    """
    names = list(ctx.names)
    expected = list(model_names)
    if names and names != expected and len(set(names)) == len(names) == len(expected) == len(ctx.values) \
            and set(names) == set(expected):
        where = {n: i for i, n in enumerate(names)}
        return np.asarray(ctx.values)[[where[n] for n in expected]], expected
    return np.asarray(ctx.values), names


# ============================================================================ the joint state
class JointStates:
    """The latest position, velocity and time of every joint, merged over joint-state messages (a robot may publish
    its arm and its gripper apart). ``refused``: why the last message that could not be used was refused (the
    node's conversion says it: NaN, ragged), "" when none was; a no-action ``no_joint_state`` repeats it."""

    def __init__(self) -> None:
        self._joints: dict[str, tuple[float, float, float]] = {}  # name -> (position, velocity, time)
        self._received: dict[str, float] = {}  # name -> when (the node's clock) its latest message came
        self._measured: dict[str, bool] = {}  # name -> whether its latest message had a velocity
        self.refused = ""

    def update(self, state: JointState, received: float) -> None:
        """Store one valid state; its joints' time is its stamp, or ``received`` (s) when it is not stamped. A
        message without velocities stores 0 (the approach starts at rest) and :meth:`at_rest` does not trust it.

        Parameters
        ----------
        state : JointState
            A valid joint state.
        received : float
            When it was received (the node's clock, s).
        """
        t = float(state.stamp) if state.stamp > 0 else float(received)
        measured = state.velocities is not None and len(state.velocities) > 0
        vel = state.velocities if measured else [0.0] * len(state.names)
        for n, q, v in zip(state.names, state.positions, vel):
            self._joints[str(n)] = (float(q), float(v), t)
            self._received[str(n)] = float(received)
            self._measured[str(n)] = measured

    def seen(self, joints: Sequence[str]) -> bool:
        """Whether a state of every one of ``joints`` was ever received (the robot publishes its joint states).

        Parameters
        ----------
        joints : sequence of str
            Joint names.

        Returns
        -------
        bool
        """
        return all(j in self._joints for j in joints)

    def at_rest(self, joints: Sequence[str], target, max_velocity: float, max_distance: float,
                after: float) -> bool:
        """Whether the arm is at rest by the states of ``joints`` received after ``after`` (the node's clock):
        every joint's measured velocity at most ``max_velocity``, or every position within ``max_distance`` of
        ``target`` (n,) (the last point of the motion).

        Parameters
        ----------
        joints : sequence of str
            Joint names.
        target : (n,) array_like
            The last point of the motion.
        max_velocity : float
            Velocity bound (rad/s or m/s).
        max_distance : float
            Distance bound to ``target``.
        after : float
            Only states received after this time count (s).

        Returns
        -------
        bool
            False while a joint has no state received after ``after``.
        """
        if not self.received_since(joints, after):
            return False
        rows = [self._joints[j] for j in joints]
        still = all(self._measured[j] for j in joints) and all(abs(v) <= max_velocity for _, v, _ in rows)
        there = all(abs(q - float(g)) <= max_distance for (q, _, _), g in zip(rows, target))
        return still or there

    def distance(self, joints: Sequence[str], target) -> float:
        """Largest |position - target| over ``joints`` (inf when one has no state).

        Parameters
        ----------
        joints : sequence of str
            Joint names.
        target : (n,) array_like
            Target positions.

        Returns
        -------
        float
        """
        if not self.seen(joints):
            return math.inf
        return max(abs(self._joints[j][0] - float(g)) for j, g in zip(joints, target))

    def received_since(self, joints: Sequence[str], t: float) -> bool:
        """Whether every one of ``joints`` came in a message received after ``t`` (the node's clock, s).

        Parameters
        ----------
        joints : sequence of str
            Joint names.
        t : float
            The node's clock (s).

        Returns
        -------
        bool
        """
        return all(self._received.get(j, -math.inf) > t for j in joints)

    def refuse(self, why: str) -> None:
        """Record why a message was not stored.

        Parameters
        ----------
        why : str
            One line.
        """
        self.refused = str(why)

    def state(self, joints: Sequence[str], now: float) -> tuple[JointState | None, float, list[str]]:
        """The state of ``joints``: (JointState of those received, stamped with the oldest one's time; its age (s),
        inf when none; the joints never received).

        Parameters
        ----------
        joints : sequence of str
            Joint names.
        now : float
            The node's clock (s).

        Returns
        -------
        state : JointState or None
        age : float
        missing : list of str
        """
        have = [j for j in joints if j in self._joints]
        missing = [j for j in joints if j not in self._joints]
        if not have:
            return None, math.inf, missing
        rows = [self._joints[j] for j in have]
        oldest = min(t for _, _, t in rows)
        return (JointState(tuple(have), tuple(q for q, _, _ in rows), tuple(v for _, v, _ in rows), oldest),
                max(0.0, float(now) - oldest), missing)


def pick_joint_state(states: JointStates, joints: Sequence[str], now: float, max_age: float, required: bool,
                     index: int, after: float | None = None) -> JointState | NoAction | None:
    """The current state a request starts from.

    Parameters
    ----------
    states : JointStates
    joints : sequence of str
        The robot's joints.
    now, max_age : float
        The node's clock and the largest age (s) of the state (0 = any age).
    required : bool
        The request sends its trajectory to a controller: no usable state is a NoAction ``no_joint_state``.
    index : int
        Request index (of the NoAction).
    after : float, optional
        When the arm's last motion ended (the node's clock): a state received before it shows the arm where it
        was, not where the motion left it, whatever its age.

    Returns
    -------
    JointState, NoAction or None
        None: not required and none fresh and complete (plan from the policy's cached seeds).
    """
    state, a, missing = states.state(joints, now)
    if missing:
        why = f"no joint state received for {', '.join(missing)}"
    elif max_age > 0 and a > max_age:
        why = f"the joint state is {a:.3g} s old (max_joint_state_age {max_age:g} s)"
    elif after is not None and not states.received_since(joints, after):
        why = f"no joint state received since the last motion ended {max(0.0, now - after):.3g} s ago"
    else:
        return state
    if not required:
        return None
    if states.refused:
        why += f" (last joint state refused: {states.refused})"
    return NoAction(index, "no_joint_state", why, {"missing": missing, "age": a})


# ============================================================================ the controller's answer
@dataclass(frozen=True)
class ExecutionOutcome:
    """The end of a request sent to a controller: ``acted`` (the motion was carried out), the no-action
    ``reason`` ("" when acted) and a one-line ``message``.

    Attributes
    ----------
    acted : bool
        The motion was carried out.
    reason : str
        The no-action reason ("" when acted).
    message : str
        One line.
    """

    acted: bool
    reason: str
    message: str


def controller_outcome(outcome: str, controller: str, error_code: int = 0, error_string: str = "",
                       timeout: float = 0.0) -> ExecutionOutcome:
    """What a request's result says about its controller goal.

    Parameters
    ----------
    outcome : str
        One of :data:`CONTROLLER_OUTCOMES`: ``succeeded`` / ``aborted`` / ``canceled`` (the goal's final status),
        ``unavailable`` (no server when the goal was sent), ``rejected``, ``no_response`` (no accept or reject
        within ``timeout``), ``timeout`` (no result within the motion's duration plus ``timeout``).
    controller : str
        The action's name (for the message).
    error_code, error_string : int, str
        The controller's result (``FollowJointTrajectory`` error codes; 0 = successful).
    timeout : float
        The node's controller timeout (s), for the message.

    Returns
    -------
    ExecutionOutcome
    """
    said = f" ({error_string})" if error_string else ""
    if outcome == "succeeded" and error_code == 0:
        return ExecutionOutcome(True, "", f"executed by {controller}")
    if outcome == "succeeded" or outcome == "aborted":
        return ExecutionOutcome(False, "controller_failed",
                                f"{controller} {'aborted' if outcome == 'aborted' else 'ended'} the motion with "
                                f"error code {error_code}{said}")
    if outcome == "canceled":
        return ExecutionOutcome(False, "canceled", f"canceled; {controller} stopped the motion (error code "
                                f"{error_code}{said})")
    if outcome == "unavailable":
        return ExecutionOutcome(False, "controller_unavailable", f"no FollowJointTrajectory server at {controller}")
    if outcome == "rejected":
        return ExecutionOutcome(False, "controller_rejected", f"{controller} rejected the trajectory")
    if outcome == "no_response":
        return ExecutionOutcome(False, "controller_failed", f"{controller} did not accept or reject the goal "
                                f"within {timeout:g} s (controller_timeout)")
    if outcome == "timeout":
        return ExecutionOutcome(False, "controller_failed", f"{controller} sent no result within the motion's "
                                f"duration + {timeout:g} s (controller_timeout); its goal was canceled")
    return ExecutionOutcome(False, "controller_failed", f"{controller}: unknown outcome {outcome!r}")


def check_tolerance(name: str, value: float) -> float:
    """A ``control_msgs/JointTolerance`` value (or a goal time tolerance, s) as a controller reads it: > 0 a bound,
    0 the controller's own default, -1 no bound.

    Parameters
    ----------
    name : str
        The tolerance's name, for the message.
    value : float
        Its value.

    Returns
    -------
    float

    Raises
    ------
    DrgmmInputError
        Any other negative value, NaN or inf (a controller would ignore every tolerance of the goal).
    """
    v = float(value)
    if not math.isfinite(v) or (v < 0.0 and v != -1.0):
        raise DrgmmInputError(f"{name} must be > 0 (a bound), 0 (the controller's default) or -1 (no bound), "
                              f"got {value}")
    return v


def progress(elapsed: float, duration: float) -> float:
    """Fraction 0..1 of a motion of ``duration`` s after ``elapsed`` s.

    Parameters
    ----------
    elapsed : float
        Seconds since the motion started.
    duration : float
        The motion's duration (s).

    Returns
    -------
    float
    """
    return 1.0 if duration <= 0 else float(min(1.0, max(0.0, elapsed / duration)))
