"""The README's Python examples run as written."""
import re
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"


def test_readme_python_blocks_run(capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks
    for code in blocks:
        exec(compile(code, str(README), "exec"), {})
    out = capsys.readouterr().out
    assert "-308.08" in out          # the tuned gains printed by the tour


def test_readme_setup_commands():
    text = README.read_text()
    assert 'pip install -e . && cartpole report' in text
    assert '`cartpole reproduce`' in text
    assert 'pip install -e ".[test]" && pytest' in text
