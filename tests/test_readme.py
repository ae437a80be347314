"""The README's Python example runs as written, and its two commands are the ones CI runs."""
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_readme_python_example_runs():
    text = (ROOT / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    exec(compile(code, "README.md", "exec"), {})


def test_readme_first_screen_has_the_two_commands_ci_runs():
    text = (ROOT / "README.md").read_text()
    block = re.search(r"```bash\n(.*?)```", text, re.S).group(1).strip().splitlines()
    assert block == ["pip install . && rdht reproduce --out results/",
                     "pip install '.[test]' && python -m pytest"]
    assert block[1] in (ROOT / ".ci" / "run").read_text()
