"""
Run folders: write a run's timeseries, summary, plots and report all or nothing.

A run folder holds ``timeseries.csv``, ``summary.json``, ``plots.png``, ``report.md`` and
``report.html``. :func:`write_run` builds the folder as a temporary sibling
``<out_dir>.tmp-<pid>`` and only then swaps it in place of ``out_dir`` (the previous folder
is renamed away first and removed afterwards), so a crash, an exception, Ctrl-C or SIGTERM
(every ``ahbm`` command turns it into an exception) leaves either the old complete folder
or the new complete folder, never a half-written one; SIGINT/SIGTERM are held during the
swap itself.
Only a hard kill (SIGKILL) can leave the ``<out_dir>.tmp-<pid>`` folder behind.
"""
import contextlib
import html
import os
from pathlib import Path
import shutil
import signal
import threading

from ahbm_ros import __version__
from ahbm_ros.errors import AhbmError
from ahbm_ros.io import plots, report, validation
from ahbm_ros.io.summary import summarize
from ahbm_ros.io.timeseries import atomic_write_json, atomic_write_text, write_csv

# Files a run folder may hold; an existing non-empty folder is replaced only if it holds one
# of the first two, so `--out` pointed at an unrelated folder never deletes it.
RUN_MARKERS = ('summary.json', 'timeseries.csv')
RUN_FILES = RUN_MARKERS + ('plots.png', 'report.md', 'report.html')


def check_replaceable(out_dir):
    """Raise AhbmError unless ``out_dir`` is absent, empty or a previous run folder."""
    out_dir = Path(os.path.abspath(out_dir))
    if not out_dir.exists() and not out_dir.is_symlink():
        return
    if not out_dir.is_dir() or out_dir.is_symlink():
        raise AhbmError(f'{out_dir}: exists and is not a run folder (not a directory)')
    if any(out_dir.iterdir()) and not any((out_dir / m).is_file() for m in RUN_MARKERS):
        raise AhbmError(f'{out_dir}: refusing to replace a folder that is not an ahbm run '
                        f'folder (it has no {" or ".join(RUN_MARKERS)}); choose another --out')


def _fix_report_paths(tmp, out_dir):
    """Make report.md/html name the final folder instead of the temporary one."""
    for name in ('report.md', 'report.html'):
        p = tmp / name
        if p.is_file():
            text = p.read_text(encoding='utf-8')
            new = text.replace(str(tmp), str(out_dir))
            new = new.replace(html.escape(str(tmp)), html.escape(str(out_dir)))
            if new != text:
                atomic_write_text(p, new)


def _targets_for(name):
    """Return the validation targets of scenario ``name`` ([] if the file is unusable)."""
    try:
        return validation.targets_for(validation.load_targets(), name)
    except (OSError, AhbmError):
        return []


def _fill(tmp, result, out_dir, vehicle_source, with_plots, extra):
    """Write every file of the run folder into ``tmp``; return the summary dict."""
    flat = dict(result.flat)
    name = flat.get('name', out_dir.name)
    summary = summarize(result.columns, result.pulse_onset_s)
    doc = {
        'summary': summary,
        'scenario': flat,
        'pulse_onset_s': float(result.pulse_onset_s),
        'wall_s': float(result.wall_s),
        'error': result.error or None,
        'vehicle_source': vehicle_source or f'scenario {name}',
        'ahbm_ros_version': __version__,
        **extra,
    }
    write_csv(tmp / 'timeseries.csv', result.columns,
              meta={'scenario': name, 'pulse_onset_s': float(result.pulse_onset_s)})
    atomic_write_json(tmp / 'summary.json', doc)
    if with_plots:
        plots.plot_run(result.columns, summary, tmp / 'plots.png', targets=_targets_for(name),
                       title=f'AHBM run: {name}')
        report.write_report(tmp)
        _fix_report_paths(tmp, out_dir)
    return summary


@contextlib.contextmanager
def _signals_held(signums=(signal.SIGINT, signal.SIGTERM)):
    """
    Hold SIGINT and SIGTERM until the block ends, then deliver them (main thread only).

    The block cannot be interrupted half-way; a signal that arrived during it is raised
    again, to its own handler, as soon as the block is done.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    previous = {s: signal.signal(s, lambda signum, _frame: caught.append(signum))
                for s in signums}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)
        for s in dict.fromkeys(caught):
            signal.raise_signal(s)


def _swap(tmp, out_dir):
    """Move the finished ``tmp`` folder to ``out_dir``, replacing a previous run folder."""
    with _signals_held():
        _rename_over(tmp, out_dir)


def _rename_over(tmp, out_dir):
    """Rename ``tmp`` to ``out_dir``; a previous ``out_dir`` is moved away, then removed."""
    old = None
    if out_dir.exists():
        old = out_dir.with_name(f'{out_dir.name}.old-{os.getpid()}')
        if old.exists():
            shutil.rmtree(old)
        os.rename(out_dir, old)
    try:
        os.rename(tmp, out_dir)
    except BaseException:
        if old is not None:
            with contextlib.suppress(OSError):
                os.rename(old, out_dir)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def write_run(result, out_dir, vehicle_source=None, plots=True, extra=None):
    """
    Write a run's folder atomically; return its summary dict.

    ``result`` is a :class:`ahbm_ros.model.loop.RunResult` (a diverged run is written up to
    the step it stopped at; its ``error`` is kept in summary.json). ``out_dir`` is created
    or replaced as a whole. ``vehicle_source`` names where the vehicle input came from
    (default: the scenario's pulse). With ``plots=False`` only timeseries.csv and
    summary.json are written (``ahbm report`` draws the plots and the report later).
    ``extra`` adds top-level entries to summary.json (e.g. the node graph's figures).
    """
    out_dir = Path(os.path.abspath(out_dir))
    if out_dir.parent == out_dir:
        raise AhbmError(f'{out_dir}: cannot use a file-system root as a run folder')
    check_replaceable(out_dir)
    tmp = out_dir.with_name(f'{out_dir.name}.tmp-{os.getpid()}')
    try:
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir(parents=True)
        summary = _fill(tmp, result, out_dir, vehicle_source, plots, extra or {})
        _swap(tmp, out_dir)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise AhbmError(f'{out_dir}: cannot write the run folder: {exc}') from exc
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return summary


def run_files(out_dir):
    """Return the paths of the run files present in ``out_dir``, in RUN_FILES order."""
    out_dir = Path(out_dir)
    return [out_dir / f for f in RUN_FILES if (out_dir / f).is_file()]
