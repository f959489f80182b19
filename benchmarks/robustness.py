"""
Robustness figures (issue 7): bad input, random input, signals to `ahbm run`, kill -9.

Prints, one section each:

- bad config/CLI inputs (tests/robust_cases.py BAD_INPUTS) tried through ``ahbm run`` and how
  many were rejected cleanly: exit 2, the error naming file, key and value, nothing written;
- seeded random ``--set`` texts and scenario YAML files: how many loaded, how many were
  rejected with a ConfigError naming their source, how many raised anything else (a bug);
- SIGINT/SIGTERM sent to ``ahbm run aeb_driver_standard --out DIR`` at several points: exit
  statuses and whether DIR was complete or absent (never partial), stray temporary folders;
- the recorder node killed with SIGKILL while messages arrive: messages published, found in
  the bag (an exact prefix?) and recovered by ``ahbm_ros.io.bags.recover_bag``.

Run: .venv/bin/python benchmarks/robustness.py [--only NAME ...] [--seed N]
Sections are the functions in FIGURES (each takes the parsed args and returns lines);
append one to add figures, e.g. graph fault injection.
"""
import argparse
import os
from pathlib import Path
import random
import signal
import sys
import tempfile
import time

DOMAIN_ID = 86   # this benchmark's own ROS domain; DDS stays on this machine
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['ROS_DOMAIN_ID'] = str(DOMAIN_ID)
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from ahbm_ros.errors import ConfigError  # noqa: E402
from ahbm_ros.model import scenario  # noqa: E402
from ahbm_ros.model.scenario_checks import read_yaml  # noqa: E402
from tests import robust_cases as cases  # noqa: E402
from tests import robust_procs as procs  # noqa: E402

N_SET_TEXTS = 2000
N_YAML_DOCS = 500
TRIGGERS = (0.1, 0.3, 0.6, '', 'timeseries.csv', 'summary.json', 'plots.png', 'report.md',
            'DIR')
KILL_ROUNDS = 3


def bad_inputs(args):
    """Feed every BAD_INPUTS case to ``ahbm run`` in process; count the clean rejections."""
    kinds, clean, failures = {}, 0, []
    for case in cases.BAD_INPUTS:
        kinds[case.kind] = kinds.get(case.kind, 0) + 1
        with tempfile.TemporaryDirectory() as d:
            problems = cases.try_bad_input(case, Path(d))
        clean += not problems
        failures += [f'    {case.id}: {p}' for p in problems]
    by_kind = ', '.join(f'{n} {k}' for k, n in kinds.items())
    return [f'bad config/CLI inputs tried: {len(cases.BAD_INPUTS)} ({by_kind})',
            f'rejected cleanly (exit 2, file/key/value named, nothing written): {clean}',
            *failures]


def _classify(load, source):
    """Run ``load()``; return 'loaded', 'rejected' (ConfigError naming source) or the bug."""
    try:
        load()
    except ConfigError as exc:
        return 'rejected' if str(exc).startswith(source) else f'unnamed: {exc}'
    except Exception as exc:   # noqa: B902 - a bug: anything but ConfigError
        return f'bug: {type(exc).__name__}: {exc}'
    return 'loaded'


def _tally(label, outcomes, wall_s):
    """Return the lines of one random-input tally."""
    loaded = outcomes.count('loaded')
    rejected = outcomes.count('rejected')
    other = [o for o in outcomes if o not in ('loaded', 'rejected')]
    lines = [f'{label}: {len(outcomes)} tried in {wall_s:.1f} s: {loaded} loaded, {rejected} '
             f'rejected with a ConfigError naming the source, {len(other)} other']
    return lines + [f'    {o[:160]}' for o in sorted(set(other))[:10]]


def random_inputs(args):
    """Seeded random --set texts (on aeb_driver_standard) and scenario YAML files."""
    rng = random.Random(args.seed)
    bases = scenario.load_bases()
    base_doc = read_yaml(scenario.find_scenario('aeb_driver_standard'))

    def one_set(text):
        """Parse and resolve one --set text."""
        return scenario.resolve(base_doc, [scenario.parse_set(text)], source='scenario',
                                bases=bases)
    start = time.perf_counter()
    texts = [cases.random_set_text(rng) for _ in range(N_SET_TEXTS)]
    sets = [_classify(lambda t=t: one_set(t), '--set') for t in texts]
    lines = _tally('random --set texts', sets, time.perf_counter() - start)
    start = time.perf_counter()
    docs = []
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / 'random.yaml'
        for _ in range(N_YAML_DOCS):
            path.write_text(cases.random_yaml_text(rng), encoding='utf-8')
            docs.append(_classify(lambda: scenario.load_scenario(path), str(path)))
    return lines + _tally('random scenario YAML files', docs, time.perf_counter() - start)


def signals(args):
    """Send SIGINT and SIGTERM to `ahbm run ... --out DIR` at each trigger; count outcomes."""
    rows, states, statuses, stray = [], {}, {}, 0
    with tempfile.TemporaryDirectory() as d:
        for i, (sig, trigger) in enumerate((s, t) for s in (signal.SIGINT, signal.SIGTERM)
                                           for t in TRIGGERS):
            out = Path(d) / f'run{i}'
            o = procs.signal_run(out, sig, trigger, DOMAIN_ID)
            state = o.state.split(':')[0]
            states[state] = states.get(state, 0) + 1
            statuses[o.status] = statuses.get(o.status, 0) + 1
            stray += bool(o.strays)
            rows.append(f'    {signal.Signals(sig).name:7s} at {str(trigger or "tmp"):14s} '
                        f'status {o.status:4d}  DIR {o.state:8s}  strays {o.strays or "-"}  '
                        f'({o.phase})')
    n = len(rows)
    ok = states.get('complete', 0) + states.get('absent', 0)
    return [f'signals sent to `ahbm run --out DIR`: {n}; DIR complete or absent: {ok} '
            f'(complete {states.get("complete", 0)}, absent {states.get("absent", 0)}, '
            f'partial {states.get("partial", 0)}); runs leaving temporary folders: {stray}',
            '  exit statuses: ' + ', '.join(f'{k}: {v}' for k, v in sorted(statuses.items())),
            *rows]


def _kill_round(folder, k):
    """Record 200 + 300 messages, kill -9 the recorder; return (published, found, recovered)."""
    from ahbm_ros.io import bags
    bag = folder / f'rec{k}'
    with procs.AccelSource(DOMAIN_ID) as source:
        proc = procs.start_recorder(bag, DOMAIN_ID)
        try:
            if not source.wait_subscribed():
                raise RuntimeError('the recorder did not subscribe')
            time.sleep(0.3)
            source.publish(200)
            time.sleep(0.8)   # several flush periods
            source.publish(300, rate_s=0.0005, start=200)
            proc.send_signal(signal.SIGKILL)
        finally:
            if proc.poll() is None:
                proc.kill()
            proc.wait()
    values = procs.read_prefix(bag / f'{bag.name}.mcap')
    exact = values == [procs.accel_value(i) for i in range(len(values))]
    from rosbags.highlevel import AnyReader
    with AnyReader([bags.recover_bag(bag)]) as reader:
        recovered = sum(1 for _ in reader.messages())
    return 500, len(values), exact, recovered


def recorder(args):
    """Kill -9 the recorder node while messages arrive; count what the bag kept."""
    lines, totals = [], [0, 0, 0]
    with tempfile.TemporaryDirectory() as d:
        for k in range(KILL_ROUNDS):
            published, found, exact, recovered = _kill_round(Path(d), k)
            totals = [totals[0] + published, totals[1] + found, totals[2] + recovered]
            lines.append(f'    round {k + 1}: published {published}, in the bag {found} '
                         f'({"an exact prefix" if exact else "NOT an exact prefix"}), '
                         f'recovered {recovered}')
    return [f'recorder kill -9: {KILL_ROUNDS} rounds, published {totals[0]}, recorded '
            f'{totals[1]} ({100.0 * totals[1] / totals[0]:.0f} %), recovered {totals[2]}',
            *lines]


FIGURES = [bad_inputs, random_inputs, signals, recorder]


def main():
    """Print the figures of every section in FIGURES (or those named by --only)."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--only', nargs='+', choices=[f.__name__ for f in FIGURES])
    parser.add_argument('--seed', type=int, default=7, help='seed of the random inputs')
    args = parser.parse_args()
    for section in FIGURES:
        if args.only and section.__name__ not in args.only:
            continue
        start = time.perf_counter()
        lines = section(args)
        print(f'== {section.__name__} ({time.perf_counter() - start:.1f} s)')
        print('\n'.join(lines), flush=True)


if __name__ == '__main__':
    main()
