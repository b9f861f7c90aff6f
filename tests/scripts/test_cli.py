"""The ``acslam`` command: every sub-command listed, --version, usage errors (exit 2, a
message naming the value, no traceback, no output folder), parsing without heavy imports,
and result files that record a command which parses back to the same options."""

from __future__ import annotations

import json
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from acslam_gym.scripts import _common, _parsers, cli

ROOT = Path(__file__).resolve().parents[2]


def _run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "acslam_gym.scripts.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


def test_help_lists_every_command_as_plain_text(capsys):
    assert cli.main(["--help"]) == 0
    text = capsys.readouterr().out
    for name in cli.COMMANDS:
        assert f"\n  {name} " in text, name
    for name in ("train", "benchmark-exploration", "soak", "bench-lms-decode",
                 "make-docs-figures"):
        assert name in cli.COMMANDS
    assert "``" not in text and ":class:" not in text


def test_every_command_has_a_parser_and_plain_help(capsys):
    for name, (module, _summary) in cli.COMMANDS.items():
        assert module in _parsers.PARSERS, name
        assert cli.main([name, "--help"]) == 0
        text = capsys.readouterr().out
        assert text.startswith(f"usage: acslam {name}"), name
        assert "--out DIR" in text, name
        assert "``" not in text and ":class:" not in text and ":func:" not in text, name
        assert _common.ACSLAM_COMMANDS[f"acslam_gym.scripts.{module}"] == name


def test_bare_command_and_version():
    bare = _run()
    assert bare.returncode == 2 and "usage: acslam" in bare.stderr
    version = _run("--version")
    import acslam_gym

    assert version.returncode == 0 and acslam_gym.__version__ in version.stdout
    unknown = _run("frobnicate")
    assert unknown.returncode == 2 and "frobnicate" in unknown.stderr


def test_parsing_imports_no_numpy_gymnasium_or_torch():
    code = (
        "import sys\n"
        "from acslam_gym.scripts import cli\n"
        "for name in cli.COMMANDS:\n"
        "    try:\n"
        "        cli.main([name, '--help'])\n"
        "    except SystemExit:\n"
        "        pass\n"
        "heavy = sorted(m for m in ('numpy', 'gymnasium', 'torch', 'numba', 'matplotlib')\n"
        "               if m in sys.modules)\n"
        "print('HEAVY', heavy)\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    assert "HEAVY []" in res.stdout


def test_mirrored_names_match_the_library():
    from acslam_gym.envs.sensors_env import NOISE_PRESETS
    from acslam_gym.scripts import bench_env, reproduce_table2
    from acslam_gym.scripts import benchmark_exploration as be

    from acslam_gym.maps import DEFAULT_MAP
    from acslam_gym.slam import FILTERS

    assert _parsers.FILTER_NAMES == tuple(FILTERS)
    assert _parsers.NOISE_PRESETS == tuple(NOISE_PRESETS)
    assert _parsers.DEFAULT_MAP == DEFAULT_MAP
    assert _parsers.TABLE2_MAPS == tuple(reproduce_table2.MAPS)
    assert set(_parsers.BENCHMARK_POLICIES) == set(be.ALL_POLICIES)
    assert _parsers.BENCHMARK_DEFAULT_POLICIES == tuple(be.DEFAULT_POLICIES)
    assert _parsers.BENCHMARK_DEFAULT_MAPS == tuple(be.DEFAULT_MAPS)
    args = bench_env.build_parser().parse_args([])
    assert set(_parsers.BENCH_ENV_CASES) == set(bench_env._cases(args))


#: (command, bad options, text the message must contain)
BAD = [
    ("demo", ["--max-steps", "-5"], "'-5'"),
    ("demo", ["--map", "bogus"], "'bogus'"),
    ("demo", ["--map", "missing.png"], "missing.png"),
    ("demo", ["--seed", "x"], "'x'"),
    ("demo", ["--gif-every", "-1"], "'-1'"),
    ("demo", ["--filter", "ekf"], "'ekf'"),
    ("table1", ["--seeds", "0"], "'0'"),
    ("table1", ["--steps", "0"], "'0'"),
    ("table1", ["--heading-noise=-1e-6"], "'-1e-6'"),
    ("table1", ["--particle-scale", "0"], "'0'"),
    ("table2", ["--seeds", "0"], "'0'"),
    ("table2", ["--maps", "sparse,bogus"], "'bogus'"),
    ("table2", ["--snapshot-coverage", "1.5"], "'1.5'"),
    ("table2", ["--frontier-directions", "1"], "'1'"),
    ("table2", ["--max-steps", "nan"], "'nan'"),
    ("benchmark-exploration", ["--seeds", "0"], "'0'"),
    ("benchmark-exploration", ["--policies", "bogus"], "'bogus'"),
    ("benchmark-exploration", ["--maps", "procedural,bogus"], "'bogus'"),
    ("benchmark-exploration", ["--workers", "0"], "'0'"),
    ("benchmark-exploration", ["--path-bin", "0"], "'0'"),
    ("benchmark-exploration", ["--frontier-model", "no/such.zip"], "no/such.zip"),
    ("train", ["--n-envs", "0"], "'0'"),
    ("train", ["--gamma", "1.5"], "'1.5'"),
    ("train", ["--timesteps", "-1"], "'-1'"),
    ("train", ["--algo", "dqn"], "'dqn'"),
    ("bench-env", ["--cases", "sensors,warp"], "'warp'"),
    ("bench-env", ["--repeats", "0"], "'0'"),
    ("bench-slam", ["--map-sizes", "100,-3"], "'-3'"),
    ("bench-slam", ["--filters", "fastslam3"], "'fastslam3'"),
    ("bench-lms-decode", ["--number", "0"], "'0'"),
    ("soak", ["--check-every", "0"], "'0'"),
    ("soak", ["--map", "atlantis"], "'atlantis'"),
    ("replay", ["--format", "npz", "--dataset-dir", "no/such/dir", "--filter", "acslam"],
     "no/such/dir"),
    ("replay", ["--format", "npz", "--dataset-dir", "."], "--filter"),
    ("real", ["--laser-port", "70000"], "'70000'"),
    ("real", ["--seconds", "0"], "'0'"),
    ("real", ["--v-max", "-1"], "'-1'"),
]


@pytest.mark.parametrize("name, argv, text", BAD, ids=[f"{n}{' '.join(a)}" for n, a, _ in BAD])
def test_bad_values_are_usage_errors(tmp_path, capsys, name, argv, text):
    out = tmp_path / "out"
    assert cli.main([name, *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"usage: acslam {name}" in err and text in err, err
    assert "Traceback" not in err
    assert not out.exists()


def test_out_must_be_a_folder(tmp_path, capsys):
    f = tmp_path / "file.json"
    f.write_text("{}")
    assert cli.main(["soak", "--out", str(f)]) == 2
    assert "is a file" in capsys.readouterr().err


def test_a_bad_value_from_the_shell_exits_2_without_traceback(tmp_path):
    res = _run("demo", "--map", "bogus", "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert res.returncode == 2
    assert "unknown map 'bogus'" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "o").exists()


def test_old_option_spellings_still_parse():
    a = _parsers.parse_args("reproduce_table1", ["--runs", "3"])
    assert a.runs == 3
    b = _parsers.parse_args("benchmark_exploration", ["--max-control-steps", "77"])
    assert b.max_steps == 77
    c = _parsers.parse_args("replay", ["--format", "npz", "--dataset-dir", ".",
                                       "--algorithm", "ceslam"])
    assert c.filter == "ceslam"
    assert "--runs" not in _parsers.build_parser("reproduce_table1").format_help()


@pytest.mark.parametrize("name", sorted(_parsers.PARSERS))
def test_the_recorded_command_parses_back_to_the_same_options(tmp_path, name):
    argv = ["--out", str(tmp_path / "a folder with spaces")]
    if name == "replay":
        argv += ["--format", "npz", "--dataset-dir", str(tmp_path), "--filter", "acslam"]
    args = _parsers.parse_args(name, argv)
    recorded = _common.command_line()
    words = shlex.split(recorded)
    assert words[0] == "acslam" and cli.COMMANDS[words[1]][0] == name
    assert vars(_parsers.parse_args(name, words[2:])) == vars(args)


def test_a_result_file_records_a_runnable_command(tmp_path):
    from acslam_gym.scripts import soak

    out = tmp_path / "soak run"
    assert soak.main(["--steps", "30", "--warmup", "5", "--check-every", "10",
                      "--out", str(out)]) == 0
    recorded = json.loads((out / "soak.json").read_text())["command"]
    words = shlex.split(recorded)
    assert words[:2] == ["acslam", "soak"]
    args = _parsers.parse_args("soak", words[2:])
    assert (args.steps, args.out) == (30, str(out))
