"""The architecture as the code shows it: imports run one way between the layers, learners use numpy only,
rerun is called from one module, and the settings the CLI offers come from their sources."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

import learners
from crawler.cli import build_parser
from crawler.envs.config import signature_mismatches

ROOT = Path(__file__).resolve().parents[1]
# What each layer may import from the project; a layer may always import itself.
ALLOWED = {
    "envs": {"crawler.errors", "crawler.atomic", "crawler.stopping", "crawler.limits"},
    "oracle": {
        "crawler.errors",
        "crawler.atomic",
        "crawler.envs",
        "crawler.stopping",
        "crawler.limits",
        "crawler.schema",
    },
    "record": {"crawler.errors"},
    "runs": {
        "crawler.errors",
        "crawler.atomic",
        "crawler.envs",
        "crawler.record",
        "learners",
        "crawler.stopping",
        "crawler.limits",
        "crawler.schema",
    },
    "studies": {
        "crawler.errors",
        "crawler.atomic",
        "crawler.envs",
        "crawler.oracle",
        "crawler.runs",
        "crawler.record",
        "learners",
        "crawler.stopping",
        "crawler.limits",
    },
}


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _project_imports(path: Path) -> set[str]:
    return {name for name in _imports(path) if name.split(".")[0] in ("crawler", "learners")}


@pytest.mark.parametrize("layer", sorted(ALLOWED))
def test_layers_import_only_what_lies_below_them(layer: str) -> None:
    package = ROOT / "crawler" / layer
    files = sorted(package.glob("*.py")) if package.is_dir() else [ROOT / "crawler" / f"{layer}.py"]
    assert files
    own = f"crawler.{layer}"
    for path in files:
        for name in _project_imports(path):
            if name == "crawler":  # the package face: only for its version string
                continue
            assert name.startswith(own) or any(
                name == allowed or name.startswith(allowed + ".") for allowed in ALLOWED[layer]
            ), f"{path.relative_to(ROOT)} imports {name}"


def test_learners_import_numpy_only() -> None:
    for path in sorted((ROOT / "learners").glob("*.py")):
        third_party = {name.split(".")[0] for name in _imports(path)} - set(sys.stdlib_module_names)
        assert third_party <= {"numpy", "learners", "__future__"}, f"{path.name}: {third_party}"


def test_rerun_is_called_from_the_recorder_only() -> None:
    for path in sorted((ROOT / "crawler").rglob("*.py")):
        uses_rerun = any(name.split(".")[0] in ("rerun", "rerun_loader_mjcf") for name in _imports(path))
        assert not uses_rerun or path.parent == ROOT / "crawler" / "record", path


def test_env_config_mirrors_every_environment_argument() -> None:
    assert signature_mismatches() == []


def _help(command: str) -> str:
    parser = build_parser()
    subparsers = next(a for a in parser._actions if a.dest == "command")
    return subparsers.choices[command].format_help()


def test_every_hyperparameter_and_env_argument_is_a_flag_with_its_defaults() -> None:
    text = re.sub(r"\s+", " ", _help("train"))
    for agent_class in learners.AGENTS.values():
        for name in learners.hyperparameter_names(agent_class):
            if name != "seed":
                assert "--" + name.replace("_", "-") + " " in text, name
    for flag in ("--arm-range LOW,HIGH", "--settle-limit", "--rest-speed", "--mass-scale", "--xml"):
        assert flag in text, flag
    assert "(default rmax)" in text and "qlearning 0.9" in text and "rmax 0.99" in text
    for command in ("optimal", "compare", "demo", "bench"):
        assert "--friction-scale" in _help(command), command


def test_version() -> None:
    result = subprocess.run([sys.executable, "-m", "crawler.cli", "--version"], capture_output=True, text=True)
    assert result.returncode == 0 and re.fullmatch(r"crawler \d+\.\d+\.\d+\n", result.stdout), result


def test_the_readme_python_example_runs_as_written(tmp_path: Path) -> None:
    import crawler
    from crawler.envs import EnvConfig
    from crawler.runs import RunConfig, start_session

    readme = (ROOT / "README.md").read_text()
    code = readme.split("## Python API", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    statements = [line for line in code.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    assert len(statements) <= 10, statements
    folder = start_session(RunConfig(decisions=100, env=EnvConfig()), tmp_path / "run", record=False).folder
    written = re.search(r'load_run\("([^"]+)"\)', code)
    assert written is not None
    namespace: dict[str, object] = {}
    exec(compile(code.replace(written.group(1), str(folder.path)), "README.md", "exec"), namespace)
    run, policy = namespace["run"], namespace["policy"]
    assert run.decision == 500 and run.evaluations[-1].greedy_speed > 0.005  # rmax crawls within 500 decisions
    assert policy.shape == (117,) and isinstance(namespace["finished"], crawler.runs.TrainingRun)


def test_the_readme_study_example_runs_as_written(tmp_path: Path) -> None:
    readme = (ROOT / "README.md").read_text()
    code = readme.split("Studies from Python", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    small = "seeds=list(range(5)), decisions=5000"
    assert small in code
    script = tmp_path / "study.py"
    script.write_text(code.replace(small, "seeds=[0], decisions=200"))  # the same calls, a smaller study
    result = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    labels = [line.split(" ")[:2] for line in result.stdout.splitlines()]
    assert labels == [
        ["qlearning", "gamma=0.9"],
        ["qlearning", "gamma=0.99"],
        ["explore", "gamma=0.9"],
        ["explore", "gamma=0.99"],
    ]
    assert (tmp_path / "logs" / "my-sweep" / "results.csv").is_file()
