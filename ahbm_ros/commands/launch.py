"""``ahbm launch``: run a scenario through the ROS 2 node graph and write its run folder."""
import json
from pathlib import Path
import sys

from ahbm_ros import interrupts
from ahbm_ros.commands import (Progress, add_input_options, add_output_options, load_inputs,
                               scenario_parser, write_run_bag)

DESCRIPTION = """\
Run one scenario through the live node graph: vehicle_source -> joint_sensor
(neural delay) -> controller (PIDs) -> occupant_plant (muscles, body, belt),
talking over ROS 2 topics, with no ros2 launch needed.  The plant records the
run and writes the same folder as `ahbm run` (timeseries.csv, summary.json with
a "graph" section of timing and input figures, plots, report).

Nodes run in separate processes by default (as `ros2 run` would start them);
--single-process puts them on one executor, which is faster.  In lockstep mode
(default) the plant waits for each control, so the result equals `ahbm run`
to the last bit; in live mode the plant is paced by the wall clock at the
control rate and uses the latest control.  While it runs, any ROS 2 tool on
this machine (same ROS_DOMAIN_ID) sees the topics listed in the README."""

EPILOG = """\
examples:
  ahbm launch aeb_driver_standard
  ahbm launch aeb_driver_standard --single-process --out out/graph
  ahbm launch aeb_passenger_standard --controller passive_controller
  ahbm launch aeb_driver_standard --mode live
  ahbm launch aeb_driver_standard --vehicle-bag bags/aeb_11mps2 --bag out/graph.mcap

Ctrl-C or SIGTERM stops every node within 2 s; what was recorded is written
(timeseries.csv and summary.json; `ahbm report DIR` draws the plots later).
exit status: 0 done, 1 the plant diverged or a node failed, 2 bad scenario,
key or value, 130 interrupted."""


def register(subparsers):
    """Add the ``launch`` parser."""
    from ahbm_ros.nodes.launch_graph import CONTROLLERS
    p = scenario_parser(subparsers, 'launch',
                        'run a scenario through the ROS 2 node graph',
                        DESCRIPTION, EPILOG)
    add_input_options(p)
    p.add_argument('--mode', choices=('lockstep', 'live'), default='lockstep',
                   help='lockstep: the plant waits for each control (exact, as fast as the '
                        'graph goes); live: paced to the wall clock (default lockstep)')
    p.add_argument('--single-process', action='store_true',
                   help='all nodes on one executor in this process (faster)')
    p.add_argument('--controller', choices=CONTROLLERS, default='postural_controller',
                   help='controller node to run (passive_controller: co-contraction only)')
    add_output_options(p)
    p.add_argument('-q', '--quiet', action='store_true',
                   help='no progress bar, no node logs and no summary table')
    p.set_defaults(func=main)


def _run_in_process(launch_graph, flat, args, out, vehicle, progress, plant):
    """
    Run the graph in this process; return (result, interrupted).

    rclpy's own signal handling stops the executor on Ctrl-C or SIGTERM (no exception is
    thrown into a node callback); a signal that came before rclpy was up stops the graph
    at its next progress report.
    """
    with interrupts.noted() as signals:
        def report(done, total):
            if signals:
                raise KeyboardInterrupt    # run_in_process stops the graph, keeps the record
            progress(done, total)
        try:
            result, _stats, interrupted = launch_graph.run_in_process(
                flat, args.mode, out, vehicle, args.controller, report, plant_params=plant)
        except Exception:
            if signals:   # rclpy shut down while the nodes were being made
                raise KeyboardInterrupt from None
            raise
    return result, interrupted or bool(signals)


def main(args):
    """Run the graph, print the summary; return the exit status."""
    import subprocess
    from ahbm_ros.commands.run import format_summary, safe_name
    from ahbm_ros.nodes import launch_graph
    flat, vehicle, note = load_inputs(args)
    out = Path(args.out) if args.out else Path('out') / safe_name(flat['name'])
    if note and not args.quiet:
        print(note, file=sys.stderr)
    total = int(round(flat['sim.end_s'] / flat['control.period_s'])) + 1
    plant = {'vehicle_source': args.vehicle_bag} if args.vehicle_bag else None
    how = 'one process' if args.single_process else 'one process per node'
    if not args.quiet:
        print(f'{flat["name"]}: node graph, {args.mode}, {how}, controller {args.controller}',
              file=sys.stderr)
    interrupted = False
    with Progress(total, label=flat['name'], enabled=not args.quiet) as progress:
        try:
            if args.single_process:
                result, interrupted = _run_in_process(launch_graph, flat, args, out, vehicle,
                                                      progress, plant)
                status = 1 if result.error and not interrupted else 0
            else:
                status = launch_graph.run_processes(
                    flat, args.mode, out, vehicle, args.controller, progress, plant,
                    log=subprocess.DEVNULL if args.quiet else None)
        except (KeyboardInterrupt, interrupts.Terminated):   # SIGTERM: as Ctrl-C
            interrupted, status = True, 130
    summary_file = out / 'summary.json'
    if interrupted:
        kept = f'; what was recorded is in {out}' if summary_file.is_file() else ''
        print(f'ahbm: interrupted{kept}', file=sys.stderr)
        return 130
    if not summary_file.is_file():
        print(f'ahbm: error: the plant wrote no {summary_file} (exit status {status})',
              file=sys.stderr)
        return 1
    doc = json.loads(summary_file.read_text(encoding='utf-8'))
    if not args.quiet:
        graph = doc.get('graph', {})
        print(f'simulated {flat["sim.end_s"]:g} s in {doc["wall_s"]:.2f} s wall time '
              f'({graph.get("mode", args.mode)}; late controls {graph.get("late_controls")}, '
              f'fallback steps {graph.get("fallback_steps")}, rejected inputs '
              f'{graph.get("rejected_inputs")})\n')
        print('\n'.join(format_summary(doc['summary'])))
        print(f'\noutputs in {out}')
    if args.bag:   # the plant's record, as the graph's topics (the bag `ahbm run --bag` writes)
        from ahbm_ros.io.timeseries import read_csv
        write_run_bag(args, read_csv(out / 'timeseries.csv'), flat,
                      'ahbm_ros node graph (occupant_plant record)')
    if doc.get('error'):
        print(f'ahbm: error: {doc["error"]}', file=sys.stderr)
        return 1
    return 0 if status == 0 else 1
