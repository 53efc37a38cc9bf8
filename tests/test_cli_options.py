"""Issue #20's rough edges of the command line: a bad option value is one line naming the option
and the value, exit code 2 as argparse's own errors, for every option that takes a value; every
argument of every command has a help text; a retarget with nothing to retarget says so."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

import pytest
from conftest import ROOT

from mocap_retarget.cli import commands
from mocap_retarget.cli.commands import build_parser

WALK = str(ROOT / "data" / "table1_walk.bvh")


def _main(argv, capsys):
    code = commands.main(argv)
    return code, capsys.readouterr().err


RETARGET = ["retarget", WALK, "-o", "{out}"]
BAD = [  # (argv after the command's required arguments, the message's start)
    (["--scale", "legs=abc"], "--scale legs=abc: the factor must be a positive number"),
    (["--scale", "legs=0"], "--scale legs=0: the factor must be a positive number"),
    (["--scale", "arms=-1.2"], "--scale arms=-1.2: the factor must be a positive number"),
    (["--scale", "legs=nan"], "--scale legs=nan: the factor must be a positive number"),
    (["--scale", "legs=inf"], "--scale legs=inf: the factor must be a positive number"),
    (["--scale", "legs"], "--scale legs: expected GROUP=FACTOR"),
    (["--scale", "tail=1.2"], "--scale tail=1.2: unknown group 'tail'"),
    (["--scale-bone", "LeftKnee=x"], "--scale-bone LeftKnee=x: the factor must be a positive number"),
    (["--scale-bone", "=2"], "--scale-bone =2: expected JOINT=FACTOR"),
    (["--tol", "-1"], "--tol -1: must be a positive number"),
    (["--tol", "abc"], "--tol abc: must be a positive number"),
    (["--max-iter", "0"], "--max-iter 0: must be a whole number >= 1"),
    (["--max-iter", "2.5"], "--max-iter 2.5: must be a whole number >= 1"),
    (["--jobs", "0"], "--jobs 0: must be a whole number >= 1"),
    (["--refine", "-1"], "--refine -1: must be a whole number >= 0"),
    (["--anchor", "-0.1"], "--anchor -0.1: must be a number >= 0"),
    (["--bone-weight", "0"], "--bone-weight 0: must be a positive number"),
    (["--contact-weight", "x"], "--contact-weight x: must be a number >= 0"),
    (["--smooth", "-1"], "--smooth -1: must be a number >= 0"),
    (["--temporal", "-0.5"], "--temporal -0.5: must be a number >= 0"),
    (["--foot-strength", "1.5"], "--foot-strength 1.5: must be a number from 0 to 1"),
    (["--up", "w"], "--up w: must be an axis"),
    (["--target-up", "q"], "--target-up q: must be an axis"),
    (["--target", "nothere.bvh"], "--target nothere.bvh: no such file"),
    (["--map", "nothere.json"], "--map nothere.json: no such file"),
    (["--fps", "0"], "--fps 0: must be a positive number of frames per second"),
    (["--fps", "abc"], "--fps abc: must be a positive number of frames per second"),
    (["--frames", "x:y"], "--frames x:y: A and B must be whole numbers"),
    (["--frames", "400:100"], "--frames 400:100: the range is empty: 400 is not before 100"),
    (["--mode", "wrong"], "argument --mode: invalid choice: 'wrong'"),  # argparse's own, naming the option
]
OTHERS = [  # (whole argv, the message's start)
    (["preview", WALK, WALK, "-o", "{out}.gif", "--width", "10"], "--width 10: must be a whole number from 64 to 8192"),
    (["preview", WALK, WALK, "-o", "{out}.gif", "--fps", "0"], "--fps 0: must be a positive number"),
    (["preview", WALK, WALK, "-o", "{out}.gif", "--end", "0"], "--end 0: must be a whole number >= 1"),
    (["preview", WALK, WALK, "-o", "{out}.gif", "--start", "-3"], "--start -3: must be a whole number >= 0"),
    (["preview", WALK, WALK, "-o", "{out}.gif", "--up", "up"], "--up up: must be an axis"),
    (["batch", str(ROOT / "data"), "{out}", "--workers", "0"], "--workers 0: must be a whole number >= 1"),
    (["batch", str(ROOT / "data"), "{out}", "--tol", "0"], "--tol 0: must be a positive number"),
    (["info", WALK, "--up", "k"], "--up k: must be an axis"),
    (["map", WALK, WALK, "--map", "nothere.json"], "--map nothere.json: no such file"),
]


@pytest.mark.parametrize("extra, message", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_a_bad_retarget_option_value_names_the_option(extra, message, tmp_path, capsys):
    code, err = _main([a.format(out=tmp_path / "o.bvh") for a in RETARGET] + extra, capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mocap-retarget retarget: error: " + message), err
    assert not (tmp_path / "o.bvh").exists()


@pytest.mark.parametrize("argv, message", OTHERS, ids=[" ".join(a[:1] + a[-2:]) for a, _ in OTHERS])
def test_a_bad_option_value_of_other_commands_names_the_option(argv, message, tmp_path, capsys):
    code, err = _main([a.format(out=tmp_path / "o") for a in argv], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"mocap-retarget {argv[0]}: error: " + message), err
    assert not list(tmp_path.iterdir())


def _value_options():
    """(command, option string) of every option that takes a value, with its action."""
    out = []
    for name, sub in _subparsers().items():
        for a in sub._actions:
            if a.option_strings and a.nargs != 0 and not isinstance(a, argparse._HelpAction):
                out.append((name, a.option_strings[-1], a))
    return out


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    (sub,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sub.choices)


def test_every_value_option_is_checked_or_chosen_or_a_path():
    """Every option that takes a value is checked where it is parsed (a numeric, axis or factor
    option, or an input file), or has argparse's choices, or names a file to write (whose
    checks are _check_output's: same as an input, a missing folder)."""
    written = {"--output", "--report", "--plot", "--progress-file", "--scheduler"}
    loose = [(c, o) for c, o, a in _value_options()
             if not isinstance(a, commands._Checked) and not a.choices and o not in written]
    assert loose == []
    tested = {a[0] for a, _ in BAD} | {o for argv, _ in OTHERS for o in argv if o.startswith("--")}
    checked = {o for _, o, a in _value_options() if isinstance(a, commands._Checked)}
    assert checked <= tested, checked - tested


def test_every_argument_of_every_command_has_a_help_text():
    missing = [(name, a.dest) for name, sub in _subparsers().items() for a in sub._actions
               if not (a.help and a.help.strip()) and a.help is not argparse.SUPPRESS]
    assert missing == []
    (sub,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    assert all(a.help for a in sub._choices_actions)  # each command's one-line help in the list


def test_retarget_help_describes_the_source_and_the_output():
    text = _subparsers()["retarget"].format_help()
    assert "the BVH clip to retarget" in text and "the retargeted BVH file to write" in text


def test_good_values_still_parse():
    args = build_parser().parse_args(RETARGET[:3] + ["o.bvh", "--scale", "legs=1.3", "--scale", "arms=0.9",
                                                     "--tol", "1e-6", "--max-iter", "50", "--jobs", "2",
                                                     "--foot-strength", "0.5", "--up=-Z", "--refine", "0"])
    assert args.scale == [("legs", "1.3"), ("arms", "0.9")] and args.tol == 1e-6 and args.max_iter == 50
    assert args.jobs == 2 and args.foot_strength == 0.5 and args.up == "-Z" and args.refine == 0
    assert build_parser().parse_args(RETARGET[:3] + ["o.bvh"]).scale == []  # the default is not shared
    d = build_parser().parse_args(RETARGET[:3] + ["o.bvh"])
    assert (d.tol, d.max_iter, d.anchor, d.bone_weight, d.refine) == (1e-5, 2000, 0.2, 8.0, 3)


# ------------------------------------------------------------------------------ nothing to retarget
def _run(*args):
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run([sys.executable, "-m", "mocap_retarget", *map(str, args)], capture_output=True, text=True,
                          env=env, cwd=ROOT, timeout=300)


def test_nothing_to_retarget_is_said_in_one_line(tmp_path):
    out = tmp_path / "o.bvh"
    r = _run("retarget", WALK, "-o", out, "--quiet")
    assert r.returncode == 0 and out.is_file()
    assert r.stderr.strip().splitlines() == [commands.NOTHING_TO_DO.format(output=out)]
    r = _run("retarget", WALK, "-o", out, "--scale", "legs=1.1", "--quiet")
    assert r.returncode == 0 and r.stderr == ""


def test_nothing_to_do_is_one_function_of_the_options():
    parse = build_parser().parse_args
    assert commands._nothing_to_do(parse(RETARGET[:3] + ["o.bvh"]))
    assert commands._nothing_to_do(parse(RETARGET[:3] + ["o.bvh", "--mode", "positions", "--method", "copy"]))
    for extra in (["--scale", "all=1"], ["--scale-bone", "LeftKnee=1.1"], ["--target", WALK]):
        assert not commands._nothing_to_do(parse(RETARGET[:3] + ["o.bvh", *extra]))
