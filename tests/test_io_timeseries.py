"""Timeseries CSV round trip and atomic writes (ahbm_ros.io.timeseries)."""
import json
import os
import time

import numpy as np
import pytest

from ahbm_ros.io import timeseries
from ahbm_ros.io.timeseries import (atomic_open, atomic_write_json, atomic_write_text,
                                    read_csv, read_meta, write_csv)


def _columns(n=3000, n_cols=150, seed=0):
    """Return a timeseries of random float64 over many magnitudes plus specials."""
    rng = np.random.default_rng(seed)
    cols = {'t_s': np.arange(n) * 1e-3}
    for i in range(n_cols - 1):
        cols[f'col{i:03d}_m'] = rng.standard_normal(n) * 10.0 ** rng.integers(-12, 6)
    cols['col000_m'][3] = np.nan
    cols['col001_m'][4] = np.inf
    cols['col001_m'][5] = -np.inf
    cols['col002_m'][:3] = [0.0, -0.0, 5e-324]
    cols['col003_m'][:3] = [np.finfo(float).max, np.finfo(float).tiny, 1.0 / 3.0]
    return cols


def _dir_names(path):
    """Return the sorted file names in a folder."""
    return sorted(os.listdir(path))


def test_round_trip_is_bit_exact_and_ordered(tmp_path):
    cols = _columns()
    p = write_csv(tmp_path / 'ts.csv', cols, meta={'pulse_onset_s': 0.5,
                                                   'scenario': {'name': 'x', 'a': [1, 2]}})
    back = read_csv(p)
    assert list(back) == list(cols)
    for k, v in cols.items():
        assert back[k].dtype == np.float64 and back[k].shape == v.shape
        np.testing.assert_array_equal(back[k], v)  # nan == nan here; exact otherwise
        assert np.array_equal(np.signbit(back[k]), np.signbit(v))
    assert read_meta(p) == {'pulse_onset_s': 0.5, 'scenario': {'name': 'x', 'a': [1, 2]}}


def test_header_row_is_column_names(tmp_path):
    cols = {'t_s': np.array([0.0, 0.001]), 'head_cg_dx_m': np.array([0.0, 1e-5])}
    p = write_csv(tmp_path / 'ts.csv', cols)
    lines = p.read_text().splitlines()
    assert lines[0] == 't_s,head_cg_dx_m'
    assert len(lines) == 3
    assert read_meta(p) is None


def test_single_and_zero_rows(tmp_path):
    one = {'t_s': np.array([0.0]), 'x_m': np.array([0.1])}
    back = read_csv(write_csv(tmp_path / 'one.csv', one))
    assert back['x_m'].tolist() == [0.1]
    zero = {'t_s': np.zeros(0), 'x_m': np.zeros(0)}
    back = read_csv(write_csv(tmp_path / 'zero.csv', zero))
    assert list(back) == ['t_s', 'x_m'] and back['t_s'].shape == (0,)


def test_write_is_fast_enough(tmp_path):
    cols = _columns()
    t0 = time.perf_counter()
    write_csv(tmp_path / 'ts.csv', cols)
    assert time.perf_counter() - t0 < 5.0  # 3000 x 150 (about 0.4 s on a laptop)


@pytest.mark.parametrize('bad', [
    {'t_s': np.zeros(3), 'x_m': np.zeros(4)},
    {'t_s': np.zeros((3, 2))},
    {'a,b': np.zeros(3)},
    {},
])
def test_bad_columns_raise(tmp_path, bad):
    with pytest.raises(ValueError):
        write_csv(tmp_path / 'ts.csv', bad)
    assert _dir_names(tmp_path) == []


def test_atomic_no_temp_file_left(tmp_path):
    write_csv(tmp_path / 'ts.csv', _columns(n=10, n_cols=5))
    atomic_write_text(tmp_path / 'a.txt', 'hello')
    atomic_write_json(tmp_path / 'a.json', {'x': 1})
    assert _dir_names(tmp_path) == ['a.json', 'a.txt', 'ts.csv']


def test_exception_mid_write_keeps_old_file(tmp_path):
    p = tmp_path / 'a.txt'
    atomic_write_text(p, 'old')
    with pytest.raises(RuntimeError):
        with atomic_open(p, 'w') as f:
            f.write('new, partial')
            raise RuntimeError('crash')
    assert p.read_text() == 'old'
    assert _dir_names(tmp_path) == ['a.txt']


def test_write_csv_failure_before_rename_keeps_old_file(tmp_path, monkeypatch):
    p = tmp_path / 'ts.csv'
    old = {'t_s': np.array([0.0, 0.001]), 'x_m': np.array([1.0, 2.0])}
    write_csv(p, old)
    before = p.read_bytes()

    def boom(fd):
        raise OSError('disk full')

    monkeypatch.setattr(timeseries.os, 'fsync', boom)
    with pytest.raises(OSError):
        write_csv(p, _columns(n=100, n_cols=5))
    assert p.read_bytes() == before
    assert _dir_names(tmp_path) == ['ts.csv']


def test_atomic_file_gets_normal_permissions(tmp_path):
    p = atomic_write_text(tmp_path / 'a.txt', 'x')
    mask = os.umask(0)
    os.umask(mask)
    assert (p.stat().st_mode & 0o777) == (0o666 & ~mask)


def test_atomic_write_json_converts_numpy(tmp_path):
    obj = {'a': np.float64(1.5), 'b': np.arange(3), 'c': np.int64(7), 'd': None,
           'e': tmp_path}
    p = atomic_write_json(tmp_path / 'sub' / 'x.json', obj)
    assert json.loads(p.read_text()) == {'a': 1.5, 'b': [0, 1, 2], 'c': 7, 'd': None,
                                         'e': str(tmp_path)}
