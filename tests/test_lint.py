"""Run the ROS 2 linters (ament_flake8, ament_pep257) over the package sources."""
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
TARGETS = ('ahbm_ros', 'tests', 'launch', 'setup.py')


def _targets():
    """Return the lint targets that exist, as paths relative to the repository."""
    return [t for t in TARGETS if (REPO / t).exists()]


@pytest.fixture
def in_repo(monkeypatch):
    monkeypatch.chdir(REPO)   # ament_flake8 walks the working directory for AMENT_IGNORE


def test_flake8(in_repo):
    from ament_flake8.main import main_with_errors
    rc, errors = main_with_errors(argv=_targets())
    assert rc == 0, f'{len(errors)} flake8 errors:\n' + '\n'.join(errors)


def test_pep257(in_repo, capsys):
    from ament_pep257.main import main
    rc = main(argv=_targets())
    out = capsys.readouterr()
    problems = [line for line in out.out.splitlines() if not line.startswith('checking ')]
    assert rc == 0, 'pep257 errors:\n' + '\n'.join(problems) + out.err


def test_targets_exist():
    assert os.path.isfile(REPO / 'setup.py')
    assert (REPO / 'ahbm_ros').is_dir() and (REPO / 'tests').is_dir()
