"""README's two commands are exactly what CI runs (the brief's landing rule)."""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _readme_commands():
    text = (ROOT / 'README.md').read_text(encoding='utf-8')
    return [b.strip() for b in re.findall(r'```bash\n(.*?)```', text, flags=re.S)][:2]


def test_ci_runs_the_readme_commands_verbatim():
    setup, tests = _readme_commands()
    ci = (ROOT / '.ci' / 'run').read_text(encoding='utf-8').splitlines()
    assert setup in ci and tests in ci
    assert '.venv' in setup


def test_ci_keeps_dds_on_this_machine():
    ci = (ROOT / '.ci' / 'run').read_text(encoding='utf-8')
    assert 'ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST' in ci and 'ROS_DOMAIN_ID' in ci
