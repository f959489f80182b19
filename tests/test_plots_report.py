"""Run overview plot and per-run report (ahbm_ros.io.plots, ahbm_ros.io.report)."""
import json
import os
import time

import matplotlib.image
import numpy as np

from ahbm_ros.io.plots import CONTROLLERS, plot_run
from ahbm_ros.io.report import write_report
from ahbm_ros.io.summary import GROUPS, summarize
from ahbm_ros.io.timeseries import atomic_write_json, write_csv
from ahbm_ros.io.validation import load_targets, targets_for

ONSET = 0.5


def synthetic_columns(n=3000, head_amp=0.232, pretension=False):
    """Return a full synthetic timeseries with the ARCHITECTURE.md column names."""
    t = np.arange(n) * 1e-3
    tau = np.clip(t - ONSET, 0.0, None)
    x = np.sin(np.pi * np.clip(tau / 1.6, 0.0, 1.0)) * np.exp(-0.8 * tau)
    x /= x.max()  # peak head forward = head_amp
    cols = {'t_s': t,
            'vehicle_accel_x_mps2': -11.0 * np.clip(tau / 0.15, 0, 1) * (t < ONSET + 1.6),
            'pretension_command_n': 170.0 * ((t > ONSET - 0.2) & pretension)}
    for i, c in enumerate(CONTROLLERS):
        ang = 0.3 / (i + 1) * x
        cols[f'angle_{c}_rad'] = ang
        cols[f'rate_{c}_radps'] = np.gradient(ang, t)
        cols[f'delayed_{c}_rad'] = np.concatenate([np.zeros(20), ang[:-20]])
        cols[f'reference_{c}_rad'] = np.zeros(n)
        cols[f'u_{c}'] = -0.5 * ang
    for j, g in enumerate(GROUPS):
        na = 0.005 + 0.04 / (1 + np.exp(-(t - ONSET - 0.08 - 0.004 * j) / 0.01))
        for p in ('us', 'ne', 'na'):
            cols[f'{p}_{g}'] = na
        cols[f'force_{g}_n'] = 500.0 * na
    cols.update(belt_shoulder_force_n=30 + 400 * x, belt_lap_force_n=40 + 250 * x,
                belt_payout_m=0.01 * x, retractor_locked=(tau > 0.05).astype(float),
                seat_pan_force_n=600 - 100 * x, seat_back_force_n=300 - 250 * x,
                wheel_force_n=np.zeros(n))
    for lm, a in (('head_cg', head_amp), ('t1', 0.6 * head_amp), ('sternum', 0.4 * head_amp)):
        cols[f'{lm}_x_m'] = 0.3 + a * x
        cols[f'{lm}_z_m'] = np.full(n, 0.8)
        cols[f'{lm}_dx_m'] = a * x
        cols[f'{lm}_dz_m'] = -0.1 * a * x
    return cols


def _png_shape(path):
    """Return the image array shape of a PNG file."""
    return matplotlib.image.imread(str(path)).shape


def test_plot_run_writes_png(tmp_path):
    cols = synthetic_columns()
    s = summarize(cols, ONSET)
    targets = targets_for(load_targets(), 'aeb_passenger_standard')
    p = plot_run(cols, s, tmp_path / 'plots.png', targets=targets, title='synthetic')
    assert p == tmp_path / 'plots.png'
    assert p.stat().st_size > 10_000
    h, w, ch = _png_shape(p)
    assert h >= 600 and w >= 1000 and ch in (3, 4)
    assert os.listdir(tmp_path) == ['plots.png']


def test_plot_run_partial_columns(tmp_path):
    t = np.arange(500) * 1e-3
    cols = {'t_s': t, 'head_cg_dx_m': 0.1 * np.sin(t)}
    p = plot_run(cols, summarize(cols, 0.1), tmp_path / 'p.png')
    assert len(_png_shape(p)) == 3


def _make_run(root, name, cols, pretension=False):
    """Write a run folder (timeseries.csv, summary.json) for scenario ``name``."""
    run = root / name
    s = summarize(cols, ONSET)
    scenario = {'name': name, 'occupant': 'passenger', 'pulse': {'peak_mps2': 11.0},
                'pretension': {'enabled': pretension, 'force_n': 170.0}}
    write_csv(run / 'timeseries.csv', cols, meta={'pulse_onset_s': ONSET, 'scenario': scenario})
    atomic_write_json(run / 'summary.json',
                      {'summary': s, 'scenario': scenario, 'pulse_onset_s': ONSET})
    return run, s


def test_write_report(tmp_path):
    run, s = _make_run(tmp_path, 'aeb_passenger_standard', synthetic_columns())
    written = write_report(run)
    assert sorted(p.name for p in written) == ['plots.png', 'report.html', 'report.md']
    assert sorted(os.listdir(run)) == ['plots.png', 'report.html', 'report.md',
                                       'summary.json', 'timeseries.csv']
    html = (run / 'report.html').read_text()
    md = (run / 'report.md').read_text()
    for key in s:
        if not key.endswith('_t_s'):
            assert key in html and key in md, key
    assert 'data:image/png;base64,' in html and '![run overview](plots.png)' in md
    assert s['head_forward_peak_mm'] == 232.0
    c2 = html[html.index('<td>C2</td>'):]
    assert c2[:c2.index('</tr>')].endswith('<td class="PASS">PASS</td>')
    assert 'C5' in html and 'PENDING' in html       # pre-tension run not present
    assert 'pretension.force_n' in html and 'mm' in html
    assert len(_png_shape(run / 'plots.png')) == 3

    # Up-to-date plot is not redrawn; a newer summary triggers a redraw.
    assert [p.name for p in write_report(run)] == ['report.md', 'report.html']
    later = time.time() + 5
    os.utime(run / 'summary.json', (later, later))
    assert 'plots.png' in [p.name for p in write_report(run)]


def test_report_uses_sibling_run_for_reduction(tmp_path):
    _make_run(tmp_path, 'aeb_passenger_standard', synthetic_columns(head_amp=0.2))
    run, _ = _make_run(tmp_path, 'aeb_passenger_pretension_170n',
                       synthetic_columns(head_amp=0.13, pretension=True), pretension=True)
    write_report(run)
    html = (run / 'report.html').read_text()
    assert 'C5' in html and 'PENDING' not in html
    assert '<td class="PASS">PASS</td>' in html     # 1 - 130/200 = 35 %


def test_report_without_timeseries(tmp_path):
    run = tmp_path / 'r'
    atomic_write_json(run / 'summary.json', {'summary': {'head_forward_peak_mm': 100.0},
                                             'scenario': {'name': 'custom'},
                                             'pulse_onset_s': 0.5})
    written = write_report(run)
    assert [p.name for p in written] == ['report.md', 'report.html']
    assert 'head_forward_peak_mm' in json.dumps((run / 'report.html').read_text())
