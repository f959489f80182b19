"""
Processes driven from outside, shared by tests and benchmarks/robustness.py.

- :func:`signal_run` starts ``python -m ahbm_ros.cli run SCENARIO --out DIR`` from the
  repository copy, sends it a signal when a trigger fires (a delay, or a file of the run
  folder appearing in its temporary folder) and returns what it left: :class:`RunOutcome`;
  :func:`signal_command` does the same for any ``ahbm`` command that writes a run folder.
- :class:`AccelSource`, :func:`start_recorder` and :func:`read_prefix` drive the recorder
  node: publish numbered ``/vehicle/accel`` messages, record them, read back what a killed
  recorder left on disk.
"""
import collections
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

REPO = Path(__file__).resolve().parents[1]
RUN_FILES = ('timeseries.csv', 'summary.json', 'plots.png', 'report.md', 'report.html')
# Exit status of `ahbm` on a signal it handles (ahbm_ros.cli's EPILOG documents them).
HANDLED_STATUS = {signal.SIGINT: 130, signal.SIGTERM: 143}

RunOutcome = collections.namedtuple('RunOutcome', 'status state strays stderr phase')
RunOutcome.__doc__ = """\
What a signalled run left: exit ``status``, ``state`` of DIR ('complete', 'absent' or
'partial: ...'), ``strays`` (DIR.tmp-*, DIR.old-* or temporary files next to or in DIR),
the last ``stderr`` line and the ``phase`` seen when the signal was sent."""


def ros_env(domain_id):
    """Return os.environ for a child process: the repo on PYTHONPATH, DDS on localhost only."""
    return {**os.environ, 'PYTHONPATH': str(REPO), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
            'ROS_DOMAIN_ID': str(domain_id)}


def folder_state(out):
    """Return 'absent', 'complete' (every run file, summary.json valid) or 'partial: ...'."""
    if not out.exists():
        return 'absent'
    names = sorted(p.name for p in out.iterdir())
    missing = [f for f in RUN_FILES if f not in names or (out / f).stat().st_size == 0]
    if missing:
        return f'partial: {names}'
    try:
        json.loads((out / 'summary.json').read_text(encoding='utf-8'))
    except ValueError as exc:
        return f'partial: summary.json unreadable ({exc})'
    return 'complete'


def strays(out):
    """Return temporary leftovers: siblings DIR.tmp-*/DIR.old-* and .*.tmp files in DIR."""
    found = sorted(p.name for p in out.parent.glob(f'{out.name}.*'))
    if out.is_dir():
        found += sorted(f'{out.name}/{p.name}' for p in out.glob('.*.tmp'))
    return found


def _phase(out):
    """Describe how far the run got, from the files on disk."""
    tmp = sorted(out.parent.glob(f'{out.name}.tmp-*'))
    if out.exists() and not tmp:
        return 'DIR in place'
    if not tmp:
        return 'before writing'
    written = [f for f in RUN_FILES if (tmp[0] / f).exists()]
    return f'writing (done: {", ".join(written) or "none"})'


def trigger_ready(trigger, out, elapsed_s):
    """
    Return whether ``trigger`` has fired.

    A trigger is a delay in seconds after the start, or the name of a run file that has
    appeared in the temporary folder ('' = the temporary folder itself, 'DIR' = the
    finished folder).
    """
    if isinstance(trigger, (int, float)):
        return elapsed_s >= trigger
    if trigger == 'DIR':
        return out.exists()
    return any((tmp / trigger).exists() if trigger else True
               for tmp in out.parent.glob(f'{out.name}.tmp-*'))


def signal_run(out, sig, trigger, domain_id, scenario='aeb_driver_standard', timeout_s=120):
    """Run ``ahbm run scenario --out out``, send ``sig`` when ``trigger`` fires; RunOutcome."""
    return signal_command(['run', scenario, '--out', str(out)], out, sig, trigger, domain_id,
                          cwd=out.parent, timeout_s=timeout_s)


def signal_command(args, out, sig, trigger, domain_id, cwd, timeout_s=120):
    """
    Run ``ahbm args`` (in ``cwd``), send ``sig`` when ``trigger`` fires; return RunOutcome.

    ``out`` is the run folder the command writes (``trigger`` and the outcome refer to it),
    e.g. DIR/<scenario> for ``ahbm validate --out DIR``.
    """
    proc = subprocess.Popen(
        [sys.executable, '-m', 'ahbm_ros.cli', *args], cwd=cwd, env=ros_env(domain_id),
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    start = time.monotonic()
    phase = 'exited before the signal'
    while proc.poll() is None and time.monotonic() - start < timeout_s:
        if trigger_ready(trigger, out, time.monotonic() - start):
            phase = _phase(out)
            proc.send_signal(sig)
            break
        time.sleep(0.002)
    try:
        _, err = proc.communicate(timeout=timeout_s)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    last = (err.decode(errors='replace').strip().splitlines() or [''])[-1]
    return RunOutcome(proc.returncode, folder_state(out), strays(out), last, phase)


# ------------------------------------------------------------------ recorder node


def accel_value(i):
    """Return the acceleration carried by message number ``i``."""
    return -0.001 * i


def stamp_ns(i):
    """Return the header stamp (ns) of message number ``i``: i ms plus 1 ns."""
    return (i // 1000) * 10**9 + (i % 1000) * 10**6 + 1


class AccelSource:
    """A node publishing numbered AccelStamped messages on /vehicle/accel (context manager)."""

    def __init__(self, domain_id):
        """Remember the ROS domain; the node is created on ``__enter__``."""
        self.domain_id = domain_id
        self.context = self.node = self.publisher = None

    def __enter__(self):
        """Create the rclpy context, node and publisher."""
        import rclpy
        from geometry_msgs.msg import AccelStamped
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=self.domain_id)
        self.node = rclpy.create_node('robust_accel_source', context=self.context)
        self.publisher = self.node.create_publisher(AccelStamped, '/vehicle/accel', 100)
        return self

    def wait_subscribed(self, timeout_s=30.0):
        """Wait until a subscriber (the recorder) is matched; return whether it is."""
        deadline = time.monotonic() + timeout_s
        while self.publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        return self.publisher.get_subscription_count() > 0

    def publish(self, count, rate_s=0.002, start=0):
        """Publish messages number start .. start+count-1, one every ``rate_s``."""
        from geometry_msgs.msg import AccelStamped
        for i in range(start, start + count):
            m = AccelStamped()
            ns = stamp_ns(i)
            m.header.stamp.sec, m.header.stamp.nanosec = ns // 10**9, ns % 10**9
            m.accel.linear.x = accel_value(i)
            self.publisher.publish(m)
            time.sleep(rate_s)

    def __exit__(self, *exc):
        """Destroy the node and shut the context down."""
        import rclpy
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        return False


def start_recorder(bag, domain_id, flush_period_s=0.2):
    """Start the recorder node on /vehicle/accel writing ``bag``; return the Popen."""
    return subprocess.Popen(
        [sys.executable, '-m', 'ahbm_ros.nodes.recorder', '--ros-args', '-p',
         f'bag_path:={bag}', '-p', "topics:=['/vehicle/accel']", '-p',
         f'flush_period_s:={flush_period_s}'],
        env=ros_env(domain_id), stderr=subprocess.PIPE)


def read_prefix(mcap_file):
    """Return the accel values of the messages readable in a (possibly truncated) MCAP file."""
    from mcap.reader import NonSeekingReader
    from mcap_ros2.decoder import DecoderFactory
    out = []
    with open(mcap_file, 'rb') as f:
        try:
            for _s, _c, _m, msg in NonSeekingReader(
                    f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                        log_time_order=False):
                out.append(msg.accel.linear.x)
        except Exception:   # noqa: B902 - the truncated tail
            pass
    return out
