"""
Sweep outputs: the summary table (sweep.csv) and the plot (sweep.png) of ``ahbm sweep``.

A two-key full grid is drawn as a heat map of the metric, one key as lines, anything
else as one point per case; cells are written so that read_sweep_csv gives back numbers.
"""
import csv
import io
import itertools
import json
import math
from pathlib import Path

import numpy as np

from ahbm_ros.io.timeseries import atomic_open, atomic_write_bytes

DEFAULT_METRIC = 'head_forward_peak_mm'
FIRST_COLUMNS = ('case_id',)
STATUS_COLUMNS = ('status', 'error', 'wall_s')
MAX_LINES = 12


def normalize(value):
    """Normalise a value for hashing: numbers as float, containers recursively."""
    if value is None or isinstance(value, (bool, np.bool_, str)):
        return bool(value) if isinstance(value, np.bool_) else value
    if isinstance(value, (int, float, np.number)):
        return float(value)
    if isinstance(value, (list, tuple)):
        return [normalize(v) for v in value]
    if isinstance(value, dict):
        return {str(k): normalize(v) for k, v in value.items()}
    return str(value)


def summary_keys():
    """Return the summary keys :func:`ahbm_ros.io.summary.summarize` produces, in order."""
    from ahbm_ros.io.summary import summarize
    try:
        return list(summarize({'t_s': np.zeros(0)}, 0.0))
    except Exception:  # pragma: no cover - summary of an empty run unsupported
        return []


def format_cell(value):
    """Format one CSV cell: '' for None, repr for floats, true/false for booleans."""
    if value is None:
        return ''
    if isinstance(value, (bool, np.bool_)):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return str(value)


def csv_columns(rows, keys):
    """Return the CSV column order: case_id, swept keys, status columns, then the rest."""
    cols = list(FIRST_COLUMNS) + list(keys) + list(STATUS_COLUMNS)
    extra = []
    for key in summary_keys():
        if key not in cols:
            cols.append(key)
    for row in rows:
        for key in row:
            if key not in cols and key not in extra and key != 'cached':
                extra.append(key)
    return cols + extra


def write_sweep_csv(rows, keys, path):
    """Write ``rows`` as a CSV (one line per case) atomically; return the Path."""
    cols = csv_columns(rows, keys)
    with atomic_open(path, 'w', newline='') as f:
        writer = csv.writer(f, lineterminator='\n')
        writer.writerow(cols)
        for row in rows:
            writer.writerow([format_cell(row.get(c)) for c in cols])
    return Path(path)


def read_sweep_csv(path):
    """Read a sweep CSV back as a list of dicts of strings (empty cells as '')."""
    with open(path, encoding='utf-8', newline='') as f:
        return list(csv.DictReader(f))


def _number(value):
    """Return ``value`` as a float (NaN if missing or not a number)."""
    if value is None or isinstance(value, (bool, np.bool_)):
        return math.nan
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _is_number(value):
    """Return True for real numbers that are not booleans."""
    return isinstance(value, (int, float, np.number)) and not isinstance(value, (bool, np.bool_))


def format_value(value):
    """Format a swept value for an axis label."""
    if isinstance(value, float):
        return f'{value:.4g}'
    return str(value)


def grid_layout(rows, keys):
    """
    Return the distinct values of each key if ``rows`` form a complete grid, else None.

    Numeric values are sorted; others keep their first-seen order.
    """
    if not keys or not rows:
        return None
    levels = []
    for key in keys:
        vals = []
        for row in rows:
            if key not in row:
                return None
            if not any(normalize(row[key]) == normalize(v) for v in vals):
                vals.append(row[key])
        if all(_is_number(v) for v in vals):
            vals = sorted(vals, key=float)
        levels.append(vals)
    combos = {json.dumps(normalize([row[k] for k in keys])) for row in rows}
    if len(combos) != len(rows) or len(rows) != math.prod(len(v) for v in levels):
        return None
    return levels


def _index(levels, value):
    """Return the position of ``value`` in ``levels`` (compared like case ids)."""
    target = normalize(value)
    return next(i for i, v in enumerate(levels) if normalize(v) == target)


def _heat_map(fig, ax, rows, keys, levels, metric):
    """Draw a heat map of ``metric`` over a two-key grid, values written in the cells."""
    nx, ny = len(levels[0]), len(levels[1])
    z = np.full((ny, nx), np.nan)
    status = np.full((ny, nx), '', dtype=object)
    for row in rows:
        i, j = _index(levels[0], row[keys[0]]), _index(levels[1], row[keys[1]])
        z[j, i] = _number(row.get(metric))
        status[j, i] = row.get('status', '')
    import matplotlib
    cmap = matplotlib.colormaps['viridis'].with_extremes(bad='lightgrey')
    im = ax.imshow(np.ma.masked_invalid(z), origin='lower', aspect='auto', cmap=cmap)
    fig.colorbar(im, ax=ax, label=metric)
    finite = z[np.isfinite(z)]
    lo, hi = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
    for j in range(ny):
        for i in range(nx):
            v = z[j, i]
            if np.isfinite(v):
                dark = hi > lo and (v - lo) / (hi - lo) < 0.5
                text = f'{v:.4g}' + ('' if status[j, i] == 'ok' else f'\n{status[j, i]}')
                ax.text(i, j, text, ha='center', va='center', fontsize=8,
                        color='white' if dark else 'black')
            else:
                ax.text(i, j, status[j, i] or 'n/a', ha='center', va='center', fontsize=8,
                        color='darkred')
    ax.set_xticks(range(nx), [format_value(v) for v in levels[0]])
    ax.set_yticks(range(ny), [format_value(v) for v in levels[1]])
    ax.set_xlabel(keys[0])
    ax.set_ylabel(keys[1])


def _lines(ax, rows, keys, levels, metric):
    """Draw ``metric`` against the first key, one line per combination of the others."""
    numeric = all(_is_number(v) for v in levels[0])
    xs = [float(v) for v in levels[0]] if numeric else list(range(len(levels[0])))
    others = list(itertools.product(*levels[1:]))
    for combo in others:
        y = np.full(len(xs), np.nan)
        for row in rows:
            if all(normalize(row[k]) == normalize(v) for k, v in zip(keys[1:], combo)):
                y[_index(levels[0], row[keys[0]])] = _number(row.get(metric))
        label = ', '.join(f'{k.rsplit(".", 1)[-1]}={format_value(v)}'
                          for k, v in zip(keys[1:], combo))
        ax.plot(xs, y, 'o-', label=label or None)
    if not numeric:
        ax.set_xticks(xs, [format_value(v) for v in levels[0]])
    ax.set_xlabel(keys[0])
    ax.set_ylabel(metric)
    if len(others) > 1:
        ax.legend(fontsize=7)
    ax.grid(True, alpha=0.3)


def _by_case(ax, rows, keys, metric):
    """Draw ``metric`` against the case number, cases labelled by their values."""
    x = np.arange(len(rows))
    y = np.array([_number(r.get(metric)) for r in rows])
    ax.plot(x, y, 'o-')
    bad = [i for i, r in enumerate(rows) if r.get('status') != 'ok']
    if bad:
        ax.plot(x[bad], np.where(np.isfinite(y[bad]), y[bad], np.nanmin(y) if
                np.isfinite(y).any() else 0.0), 'x', color='red', label='failed / diverged')
        ax.legend(fontsize=7)
    labels = [', '.join(f'{k.rsplit(".", 1)[-1]}={format_value(r.get(k))}' for k in keys if k in r)
              for r in rows]
    if len(rows) <= 40:
        ax.set_xticks(x, labels or [str(i) for i in x], rotation=60, ha='right', fontsize=7)
    ax.set_xlabel('case')
    ax.set_ylabel(metric)
    ax.grid(True, alpha=0.3)


def plot_sweep(rows, keys, metric=DEFAULT_METRIC, path=None, title=''):
    """
    Plot ``metric`` over the cases and write the PNG atomically to ``path``; return the Path.

    A complete two-key grid is a heat map with the values written in the cells (grey:
    no value, with the case's status); a complete grid of one key (or of three and more,
    up to 12 lines) is drawn as lines against the first key; anything else against the
    case number.
    """
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.figure import Figure
    levels = grid_layout(rows, keys)
    fig = Figure(figsize=(8, 6), dpi=100)
    ax = fig.add_subplot(1, 1, 1)
    if levels is not None and len(keys) == 2:
        _heat_map(fig, ax, rows, keys, levels, metric)
    elif levels is not None and math.prod(len(v) for v in levels[1:]) <= MAX_LINES:
        _lines(ax, rows, keys, levels, metric)
    else:
        _by_case(ax, rows, keys, metric)
    n_bad = sum(r.get('status') != 'ok' for r in rows)
    note = f' ({n_bad} of {len(rows)} cases not ok)' if n_bad else ''
    ax.set_title(f'{title or "ahbm sweep"}: {metric}{note}', fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format='png')
    return atomic_write_bytes(path, buf.getvalue())
