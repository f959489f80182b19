"""``ahbm report``: (re)write plots.png, report.md and report.html of a run folder."""
import argparse
import json
from pathlib import Path

from ahbm_ros.errors import AhbmError

DESCRIPTION = """\
(Re)write the report of a run folder written by `ahbm run` or `ahbm validate`:
plots.png (redrawn if older than the data), report.md and report.html with the
summary, the validation targets of the scenario and every scenario parameter.
Relative targets (C5, C6) use sibling run folders of the other scenario."""

EPILOG = """\
examples:
  ahbm report out/aeb_driver_standard
  ahbm report out/validate/aeb_passenger_pretension_170n"""


def register(subparsers):
    """Add the ``report`` parser."""
    p = subparsers.add_parser('report', help='write the report of a run folder',
                              description=DESCRIPTION, epilog=EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('dir', metavar='DIR', help='run folder (holds summary.json)')
    p.set_defaults(func=main)


def check_run_folder(run_dir):
    """Raise AhbmError unless ``run_dir`` holds a readable summary.json."""
    sj = run_dir / 'summary.json'
    if not sj.is_file():
        raise AhbmError(f'{run_dir}: not a run folder (no summary.json); write one with '
                        '`ahbm run SCENARIO --out DIR`')
    try:
        doc = json.loads(sj.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise AhbmError(f'{sj}: unreadable: {exc}') from exc
    if not isinstance(doc, dict) or not isinstance(doc.get('summary'), dict):
        raise AhbmError(f'{sj}: not an ahbm summary (no "summary" mapping)')


def main(args):
    """Write the report and print the paths written; return 0."""
    from ahbm_ros.io.report import write_report
    run_dir = Path(args.dir)
    check_run_folder(run_dir)
    for path in write_report(run_dir):
        print(path)
    return 0
