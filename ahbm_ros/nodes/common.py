"""
What the ahbm_ros nodes share: topics, QoS, message conversions, parameters, spinning.

Nothing here computes the model; the nodes call ``ahbm_ros.model`` and only
convert messages.  Time on every topic is event time (t = 0 at the end of
settling), carried in ``header.stamp``; a control step k is stamped
``k * control.period_s`` and a receiver gets k back with :func:`step_of`.
"""
from array import array
import bisect
import contextlib
import os
import signal
import sys

import numpy as np
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ahbm_ros.errors import AhbmError

FRAME_ID = 'base_link'  # vehicle frame, REP-103: x forward, y left, z up
# Topic names relative to the node namespace (so a namespace moves the whole graph),
# except the ROS-wide /clock and /diagnostics.
CLOCK = '/clock'
DIAGNOSTICS = '/diagnostics'
ACCEL = 'vehicle/accel'
PRETENSION = 'vehicle/belt_pretension'
ANGLES = 'occupant/controlled_angles'
DELAYED = 'occupant/delayed_angles'
CONTROL = 'occupant/control'
JOINT_STATES = 'occupant/joint_states'
MUSCLES = 'occupant/muscles'
MARKERS = 'occupant/markers'
FORCES = {'belt_shoulder_force_n': 'occupant/belt/shoulder',
          'belt_lap_force_n': 'occupant/belt/lap', 'seat_pan_force_n': 'occupant/seat/pan',
          'seat_back_force_n': 'occupant/seat/back', 'wheel_force_n': 'occupant/steering_wheel'}
MODES = ('lockstep', 'live')
VEHICLE_STAMPS = ('event', 'arrival')
#: Lockstep repair: a plant that stalls re-publishes its last REPLAY_STEPS angle samples, the
#: sensor re-answers them and the controller repeats its cached controls, so a sample lost
#: on the way (e.g. a late joiner's first burst) is filled in and the loop never deadlocks.
REPLAY_STEPS = 64
#: A sensor or controller whose first sample is at or beyond this step joined a graph that
#: was already running (a restart) and starts there; before it, the run starts at step 0.
JOIN_STEP = 64


def _qos(depth, durability):
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


#: Control loop (angles, delayed angles, control): reliable, and transient-local so a node
#: that starts late still gets the sample the graph waits on (no deadlock).
LOOP_QOS = _qos(100, DurabilityPolicy.TRANSIENT_LOCAL)
#: Vehicle inputs are published ahead of the clock: deep enough for the look-ahead window.
VEHICLE_QOS = _qos(1000, DurabilityPolicy.TRANSIENT_LOCAL)
#: Plant outputs, /clock and /diagnostics: reliable, volatile (any default subscriber matches).
OUTPUT_QOS = _qos(10, DurabilityPolicy.VOLATILE)


def to_stamp(t_s):
    """Return event time t_s (s) as a builtin_interfaces/Time."""
    from builtin_interfaces.msg import Time
    ns = int(round(t_s * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_ns(stamp):
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def step_of(stamp, period_ns):
    """Return the control step whose grid time is nearest to ``stamp``."""
    return (stamp_ns(stamp) + period_ns // 2) // period_ns


def farray(values):
    """Return values as an array('d'), the fast path of rosidl float64 sequences."""
    out = array('d')
    out.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    return out


def values(msg, field, names):
    """Return ``msg.<field>`` as float64 (len(names),) in ``names`` order (by msg.name)."""
    seq = getattr(msg, field)
    if tuple(msg.name) == names and len(seq) == len(names):
        return np.array(seq, dtype=np.float64)
    index = {n: i for i, n in enumerate(msg.name)}
    missing = [n for n in names if n not in index or index[n] >= len(seq)]
    if missing:
        raise AhbmError(f'{field}: no value for {", ".join(missing)}')
    return np.array([seq[index[n]] for n in names], dtype=np.float64)


def joint_state(names):
    """Return a reusable sensor_msgs/JointState with ``names`` set (fill, then publish)."""
    from sensor_msgs.msg import JointState
    msg = JointState()
    msg.name = list(names)
    return msg


class StampedInput:
    """
    Samples of one stamped input (vehicle data), read at a step's time with zero-order hold.

    ``covers(t)``: a sample at or after t exists, so the value at t is final.
    ``at(t)``: value of the latest sample stamped at or before t (1 µs tolerance), or None.
    """

    TOL_NS = 1000

    def __init__(self):
        """Start empty."""
        self.t_ns = []
        self.values = []

    def push(self, t_ns, value):
        """Store a sample; a repeated stamp replaces the earlier value."""
        i = bisect.bisect_left(self.t_ns, t_ns)
        if i < len(self.t_ns) and self.t_ns[i] == t_ns:
            self.values[i] = value
            return
        self.t_ns.insert(i, t_ns)
        self.values.insert(i, value)

    def covers(self, t_ns):
        """Return True if a sample at or after t_ns has arrived."""
        return bool(self.t_ns) and self.t_ns[-1] >= t_ns - self.TOL_NS

    def at(self, t_ns):
        """Return the zero-order-hold value at t_ns (None before the first sample)."""
        i = bisect.bisect_right(self.t_ns, t_ns + self.TOL_NS) - 1
        if i < 0:
            return None
        if i > 512:  # drop samples no later query can need (time only moves forward)
            del self.t_ns[:i - 1]
            del self.values[:i - 1]
            i = 1
        return self.values[i]


def _within(values, lo, hi):
    """Return True if every value is in [lo, hi] (False for NaN): one pass, no temporaries."""
    if len(values) == 1:
        return lo <= values[0] <= hi
    return bool(lo <= values.min()) and bool(values.max() <= hi)


class InputGate:
    """
    Checks of incoming samples: finite, in range, right frame, sane stamp.

    A rejected sample is dropped and counted by reason (reported on /diagnostics);
    the receiver keeps its last good input.  ``check`` returns None or the reason.
    """

    def __init__(self, frame_id, max_future_s, max_past_s):
        """Accept frames ``frame_id``; stamps within [now - max_past_s, now + max_future_s]."""
        self.frame_id = frame_id
        self.max_future_ns = int(max_future_s * 1e9)
        self.max_past_ns = int(max_past_s * 1e9)
        self.last_ns = {}
        self.rejected = {}
        self.last_reason = ''

    def check(self, topic, msg, values, lo, hi, now_ns, stamps='event'):
        """
        Return None if the sample is good, else why it is rejected (and count it).

        ``stamps``: 'event' (vehicle data stamped in event time: every check), 'loop'
        (control-loop topics, keyed by step, frame-less: values and not too far ahead) or
        'arrival' (a real vehicle's data, timed on arrival: frame and values only).
        """
        t_ns = stamp_ns(msg.header.stamp)
        kind = reason = None
        framed = stamps != 'loop'
        timed = stamps != 'arrival'
        stamps = stamps == 'event'
        if framed and msg.header.frame_id != self.frame_id:
            kind, reason = 'frame_id', f'frame_id {msg.header.frame_id!r}, expected ' \
                f'{self.frame_id!r}'
        elif not _within(values, lo, hi):
            if not np.all(np.isfinite(values)):
                kind, reason = 'non-finite', 'non-finite value'
            else:
                bad = values[(values < lo) | (values > hi)][0]
                kind, reason = 'range', f'value {bad:g} outside [{lo:g}, {hi:g}]'
        elif timed and t_ns > now_ns + self.max_future_ns:
            kind, reason = 'future', f'stamp {t_ns * 1e-9:.3f} s too far ahead of ' \
                f't = {now_ns * 1e-9:.3f} s'
        elif stamps and t_ns < now_ns - self.max_past_ns:
            kind, reason = 'past', f'stamp {t_ns * 1e-9:.3f} s too old at ' \
                f't = {now_ns * 1e-9:.3f} s'
        elif stamps and t_ns < self.last_ns.get(topic, -2**62) - StampedInput.TOL_NS:
            kind, reason = 'backwards', 'stamp going backwards'
        if reason is None:
            self.last_ns[topic] = max(t_ns, self.last_ns.get(topic, t_ns))
            return None
        key = f'rejected {topic} ({kind})'
        self.rejected[key] = self.rejected.get(key, 0) + 1
        self.last_reason = f'{topic}: {reason}'
        return reason

    def total(self):
        """Return the number of samples rejected so far."""
        return sum(self.rejected.values())


# -- parameters ---------------------------------------------------------------------------

def declare(node, name, default, description, lo=None, hi=None, read_only=False,
            choices=None):
    """
    Declare a parameter with a descriptor (description, range, read-only); return its value.

    Floats get a FloatingPointRange and ints an IntegerRange from ``lo``/``hi``;
    ``choices`` lists a string parameter's valid values (checked here).
    """
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
    desc = ParameterDescriptor(name=name, description=description, read_only=read_only)
    if isinstance(default, bool):
        pass
    elif isinstance(default, float):
        desc.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi),
                                                        step=0.0)]
    elif isinstance(default, int):
        desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    if choices:
        desc.additional_constraints = 'one of: ' + ', '.join(choices)
    if isinstance(default, list):
        value = node.declare_parameter(name, Parameter.Type.STRING_ARRAY, desc).value
        value = list(value or default)
    else:
        value = node.declare_parameter(name, default, desc).value
    if choices and value not in choices:
        raise AhbmError(f'parameter {name}: must be one of {", ".join(choices)}, got {value!r}')
    return value


def set_result(ok=True, reason=''):
    """Return an rcl_interfaces/SetParametersResult."""
    from rcl_interfaces.msg import SetParametersResult
    return SetParametersResult(successful=ok, reason=reason)


class ModelNode(Node):
    """
    Base of the graph's nodes: scenario parameters, diagnostics and a ``finished`` future.

    Parameters every node has: ``scenario`` (name under config/scenarios or a YAML path),
    ``set`` (``key=value`` overrides, as ``ahbm run --set``) and ``mode`` (lockstep or
    live); all read-only.  ``flat`` (a resolved scenario) replaces them in-process.
    Nodes other than the plant default to ``use_sim_time: true`` (the plant's /clock).
    """

    def __init__(self, name, flat=None, sim_time=True, **kwargs):
        """Create the node and resolve its scenario."""
        super().__init__(name, **kwargs)
        if sim_time and 'use_sim_time' not in getattr(self, '_parameter_overrides', {}):
            self.set_parameters([Parameter('use_sim_time', value=True)])
        from ahbm_ros.model.scenario import load_scenario, parse_set
        scenario = declare(self, 'scenario', flat['name'] if flat else 'aeb_driver_standard',
                           'scenario name (config/scenarios) or YAML path', read_only=True)
        sets = declare(self, 'set', [], 'scenario overrides key=value, as ahbm run --set; give '
                       'every node the same (they all settle the same model)', read_only=True)
        self.mode = declare(self, 'mode', 'lockstep', 'lockstep: the plant waits for each '
                            'control; live: paced to the wall clock, zero-order hold',
                            read_only=True, choices=MODES)
        self.flat = flat if flat is not None else load_scenario(
            scenario, [parse_set(s) for s in sets])
        self.period_s = float(self.flat['control.period_s'])
        self.period_ns = int(round(self.period_s * 1e9))
        self.n_steps = int(round(self.flat['sim.end_s'] / self.period_s)) + 1
        self.finished = rclpy.task.Future()
        from diagnostic_msgs.msg import DiagnosticArray
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, OUTPUT_QOS)
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self.publish_diagnostics, clock=self.steady)

    def status(self):
        """Return (level 0/1/2, message, {key: value}) for /diagnostics (override)."""
        return 0, 'running', {}

    def publish_diagnostics(self):
        """Publish this node's DiagnosticStatus on /diagnostics."""
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        level, message, values = self.status()
        st = DiagnosticStatus(level=bytes([level]), name=self.get_fully_qualified_name(),
                              message=message, hardware_id='ahbm_ros')
        st.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)

    def close(self):
        """Release what the node holds before it is destroyed (override)."""


# -- spinning -----------------------------------------------------------------------------

def make_executor(kind=None, context=None):
    """
    Return the executor the graph spins: 'events' (default) or 'single'.

    ``AHBM_EXECUTOR`` selects it when ``kind`` is None.  The EventsExecutor is about ten
    times cheaper per message here (benchmarks/graph_benchmark.py); it must be spun
    from the main thread with :func:`spin_until`, never with ``spin()``.
    """
    kind = kind or os.environ.get('AHBM_EXECUTOR', 'events')
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    if kind == 'single':
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor(context=context)
    raise AhbmError(f'AHBM_EXECUTOR: must be events or single, got {kind!r}')


def spin_until(executor, future, timeout_s=None):
    """
    Spin until ``future`` is done; raise ExternalShutdownException on shutdown (SIGTERM).

    Spins in short slices: the EventsExecutor's blocking calls ignore a shutdown.
    """
    import time
    end = None if timeout_s is None else time.monotonic() + timeout_s
    while not future.done():
        if not executor.context.ok():
            raise ExternalShutdownException()
        if end is not None and time.monotonic() > end:
            return False
        try:
            executor.spin_until_future_complete(future, timeout_sec=0.1)
        except RCLError:
            if executor.context.ok():
                raise
            raise ExternalShutdownException() from None  # shut down while entering a wait
    return True


def run_node(node_cls, args=None):
    """
    Run one node in its own process until it finishes, Ctrl-C or SIGTERM; return exit status.

    Shutdown is always clean: the node's ``close`` runs (the plant saves its record), the
    node is destroyed and rclpy shut down.  Status 1 if the plant diverged, 2 for a
    configuration error.  The process then ends with ``os._exit``: everything is closed
    and flushed by then, and the EventsExecutor's C++ destructor can abort ("callbacks
    remaining") during interpreter teardown, which would turn a clean stop into status -6.
    """
    rclpy.init(args=args)
    node = executor = None
    status = 0
    try:
        node = node_cls()
        executor = make_executor()
        executor.add_node(node)
        node.get_logger().info('ready')
        spin_until(executor, node.finished)
        if node.finished.result() is False:
            status = 1       # the plant diverged (its record is still written)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (AhbmError, ParameterException) as exc:   # bad scenario, --set or params file
        print(f'{node_cls.__name__}: error: {exc}', file=sys.stderr)
        status = 2
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):  # a second signal must not cut the close
            signal.signal(sig, signal.SIG_IGN)
        release(node, executor)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


def release(node, executor):
    """Close and destroy ``node``, detached from ``executor`` first, then shut rclpy down."""
    try:
        if node is not None:
            node.close()
    finally:
        if executor is not None and node is not None:
            with contextlib.suppress(Exception):
                executor.remove_node(node)
        if node is not None:
            node.destroy_node()
        if executor is not None:
            with contextlib.suppress(Exception):
                executor.shutdown()
        rclpy.try_shutdown(context=node.context if node is not None else None)
