"""The README's Python example runs as written, and its CLI examples parse."""

import re
import shlex
from pathlib import Path

import pytest

from heatmon.cli import build_parser

README = (Path(__file__).resolve().parent.parent / "README.md").read_text()


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", README, flags=re.DOTALL)


@pytest.mark.slow
def test_python_example_runs(capsys):
    (code,) = _blocks("python")
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    m = namespace["m"]
    assert 0.0 <= m.T_n <= 1.0 and m.V > 0.0
    assert namespace["env"].agents == []  # the loop ran to truncation


def test_cli_examples_parse():
    parser = build_parser()
    commands = [line.split("#")[0].strip() for block in _blocks("bash") for line in
                block.splitlines() if line.strip().startswith("heatmon ")]
    assert len(commands) >= 6
    for cmd in commands:
        args = parser.parse_args(shlex.split(cmd)[1:])
        assert callable(args.func)


def _commands() -> list[str]:
    return [line.split("#")[0].strip() for block in _blocks("bash")
            for line in block.splitlines() if line.strip()]


def test_readme_commands_write_only_under_runs():
    """A clone stays as it was after the README's commands: every output is under runs/
    (or results/, git-ignored), by --out or by the command's default."""
    parser = build_parser()
    outs = []
    for cmd in _commands():
        if not cmd.startswith("heatmon "):
            continue
        args = parser.parse_args(shlex.split(cmd)[1:])
        if args.command == "train":
            outs.append(args.out or f"runs/{args.algo}")  # heatmon.cli.train's default
        elif args.command == "analyze":
            outs.append(args.dir)
        elif args.command == "plot":  # draws into the run's own folder
            outs.append(args.run_dir)
        elif getattr(args, "out", None) is not None:
            outs.append(args.out)
        else:
            assert args.command == "campaign"  # default results/NAME, git-ignored
    assert len(outs) >= 6 and all(o.startswith("runs/") for o in outs), outs


def _out_default(path: Path) -> str:
    """The source text of the ``--out`` default of a script (a module constant resolved)."""
    import ast

    tree = ast.parse(path.read_text())
    consts = {t.id: n.value for n in tree.body if isinstance(n, ast.Assign)
              for t in n.targets if isinstance(t, ast.Name)}
    for node in ast.walk(tree):
        if (isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "add_argument"
                and node.args and getattr(node.args[0], "value", None) == "--out"):
            default = next((k.value for k in node.keywords if k.arg == "default"), None)
            if isinstance(default, ast.Name):
                default = consts[default.id]
            return "None" if default is None else ast.unparse(default)
    return "None"


def test_scripts_the_readme_runs_default_to_runs():
    root = Path(__file__).resolve().parent.parent
    text = README
    assert re.search(r"(?<!\.venv/bin/)python (scripts|bench)/", text) is None
    scripts = sorted(set(re.findall(r"\.venv/bin/python (scripts/\w+\.py)", text)))
    scripts += [str(p.relative_to(root)) for p in sorted((root / "bench").glob("*.py"))]
    assert "scripts/make_readme_animation.py" in scripts and len(scripts) >= 6
    for script in scripts:
        default = _out_default(root / script)
        assert default == "None" or "runs" in default, (script, default)
