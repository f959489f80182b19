"""Rewrite multi-line docstrings to ament's pep257 layout (summary on the second line)."""
import re
import sys

for path in sys.argv[1:]:
    src = open(path).read()
    out = re.sub(r'^(\s*)(r?""")(?!\n)([^\n]*?)\n(?=(?:(?!""").)*?""")',
                 lambda m: m.group(0) if m.group(3).endswith('"""') else
                 f'{m.group(1)}{m.group(2)}\n{m.group(1)}{m.group(3)}\n',
                 src, flags=re.M | re.S)
    if out != src:
        open(path, 'w').write(out)
        print('fixed', path)
