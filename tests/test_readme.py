"""README and docs/: links that resolve, the test command CI reads, commands that parse.

* every relative link (and image) of README.md and docs/*.md points at a file of the checkout,
  and a ``#fragment`` at a heading of that file; every docs/*.md page is linked from README;
* the code block after README's ``<!-- test-command -->`` marker is what ``.ci/run`` extracts
  (with the awk program of ``.ci/run`` itself);
* every ``mocap-retarget ...`` command of README's code blocks (and of the ``bash`` blocks of
  docs/) parses with the command line's own parser, so a renamed or removed option fails here;
* README's Python example runs.
"""

from __future__ import annotations

import argparse
import json
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

from mocap_retarget.cli.commands import COMMANDS, build_parser

README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))
PAGES = [README, *DOCS]
TEST_COMMAND = 'pip install -e ".[test]" && python -m pytest -q'

_FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def _blocks(path: Path) -> list[tuple[str, str]]:
    """(language, text) of each fenced code block of a Markdown file."""
    return [(m.group(1), m.group(2)) for m in _FENCE.finditer(path.read_text(encoding="utf-8"))]


def _prose(text: str) -> str:
    """The Markdown without its code blocks and inline code (links there are not links)."""
    return re.sub(r"`[^`\n]*`", "", _FENCE.sub("", text))


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = _FENCE.sub("", path.read_text(encoding="utf-8"))
    return {_slug(m.group(1)) for m in re.finditer(r"^#{1,6}\s+(.+?)\s*#*\s*$", text, re.M)}


def _links(path: Path) -> list[str]:
    return _LINK.findall(_prose(path.read_text(encoding="utf-8")))


def test_slug_is_githubs():
    assert _slug("Looking like the source: what the method adds to the paper") == \
        "looking-like-the-source-what-the-method-adds-to-the-paper"
    assert _slug("Onto another character's rig") == "onto-another-characters-rig"
    assert _slug("`heap_kept`: the command line's malloc tuning") == "heap_kept-the-command-lines-malloc-tuning"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(page):
    broken = []
    for link in _links(page):
        if re.match(r"^[a-z][a-z0-9+.-]*:", link):  # http:, https:, mailto:
            continue
        target, _, fragment = link.partition("#")
        path = (page.parent / target).resolve() if target else page
        if not path.exists():
            broken.append(f"{link}: no file {path}")
        elif fragment and path.suffix == ".md" and fragment not in _anchors(path):
            broken.append(f"{link}: no heading #{fragment} in {path.name}")
    assert not broken, f"{page.name}: " + "; ".join(broken)


def test_every_docs_page_is_linked_from_readme():
    assert "docs/command-line.md" in _links(README)  # (the link pattern finds README's links)
    linked = {(ROOT / link.partition("#")[0]).resolve() for link in _links(README)}
    assert [p.name for p in DOCS if p.resolve() not in linked] == []


def test_preview_gif_is_an_animation_of_a_reasonable_size():
    from PIL import Image

    gif = ROOT / "docs" / "preview_walk.gif"
    assert "docs/preview_walk.gif" in _links(README)
    assert gif.stat().st_size < 2_000_000
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames > 1


# ------------------------------------------------------------------------------ the test command
def _ci_awk_program() -> str:
    """The awk program ``.ci/run`` extracts README's test command with."""
    text = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    found = re.findall(r"\$\(awk '([^']*)' README\.md\)", text)
    assert len(found) == 1, ".ci/run should read README.md's test command with one awk call"
    return found[0]


def test_test_command_block_is_what_ci_runs():
    lines = README.read_text(encoding="utf-8").splitlines()
    marker = lines.index("<!-- test-command -->")
    assert lines[marker + 1:marker + 4] == ["```bash", TEST_COMMAND, "```"]
    if shutil.which("awk") is None:
        pytest.skip("no awk to run .ci/run's extraction with")
    out = subprocess.run(["awk", _ci_awk_program(), str(README)], capture_output=True, text=True, check=True)
    assert out.stdout == TEST_COMMAND + "\n"


# ------------------------------------------------------------------------------ commands that parse
def _commands(text: str) -> list[list[str]]:
    """Each ``mocap-retarget ...`` command of a shell block, as its argument list (line
    continuations joined, comments dropped, chains split at ``&&``, ``||``, ``;`` and ``|``)."""
    out = []
    for line in text.replace("\\\n", " ").splitlines():
        lex = shlex.shlex(line, posix=True, punctuation_chars=True)
        lex.whitespace_split, lex.commenters = True, "#"
        segment: list[str] = []
        for token in [*lex, ";"]:
            if token in ("&&", "||", ";", "|", "&"):
                if segment and segment[0] == "mocap-retarget":
                    out.append(segment[1:])
                segment = []
            else:
                segment.append(token)
    return out


def _shown_commands() -> list[tuple[str, list[str]]]:
    shown = []
    for lang, text in _blocks(README):
        if lang != "python":
            shown += [("README.md", argv) for argv in _commands(text)]
    for page in DOCS:
        for lang, text in _blocks(page):
            if lang == "bash":
                shown += [(page.name, argv) for argv in _commands(text)]
    return shown


SHOWN = _shown_commands()


def test_commands_split_as_a_shell_does():
    assert _commands('a && mocap-retarget info "x y.bvh" --json # note\nmocap-retarget map a.bvh \\\n b.bvh | cat') \
        == [["info", "x y.bvh", "--json"], ["map", "a.bvh", "b.bvh"]]


def test_readme_shows_the_common_tasks():
    used = {argv[0] for page, argv in SHOWN if page == "README.md"}
    assert {"retarget", "map", "preview", "batch", "blender-addon"} <= used
    assert used <= set(COMMANDS)


def _strict_parser() -> argparse.ArgumentParser:
    """The command line's parser, with abbreviations off: README's ``--scale-bone`` must be an
    option's full name, not the prefix of a renamed one."""
    parser = build_parser()
    sub = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    for p in [parser, *(p for a in sub for p in a.choices.values())]:
        p.allow_abbrev = False
    return parser


def test_strict_parser_takes_no_abbreviation():
    with pytest.raises(SystemExit):
        _strict_parser().parse_args(["retarget", "a.bvh", "-o", "b.bvh", "--scale-b", "Knee=2"])
    assert build_parser().parse_args(["retarget", "a.bvh", "-o", "b.bvh", "--scale-b", "Knee=2"]).scale_bone


@pytest.mark.parametrize("page, argv", SHOWN, ids=[f"{p}: {' '.join(a)[:60]}" for p, a in SHOWN])
def test_shown_command_parses(page, argv, capsys):
    try:
        args = _strict_parser().parse_args(argv)
    except SystemExit as exc:
        pytest.fail(f"{page}: `mocap-retarget {shlex.join(argv)}` does not parse (exit {exc.code}): "
                    f"{capsys.readouterr().err.strip()}")
    assert args.command == argv[0]


# ------------------------------------------------------------------------------ the Python example
def test_readme_python_example_runs(tmp_path, monkeypatch):
    """In a folder with the checkout's data/ and tests/data/ (what the example reads) and out/."""
    (code,) = [text for lang, text in _blocks(README) if lang == "python"]
    (tmp_path / "tests").mkdir()
    (tmp_path / "out").mkdir()
    (tmp_path / "data").symlink_to(ROOT / "data")
    (tmp_path / "tests" / "data").symlink_to(ROOT / "tests" / "data")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(code, "README.md (python block)", "exec"), namespace)
    from mocap_retarget import read_bvh

    written = read_bvh("out/walk_legs130_api.bvh")
    assert written.n_frames == namespace["walk"].n_frames
    assert type(namespace["rig"]).__name__ == "RigTarget"
    assert namespace["on_rig"].motion.skeleton.names == read_bvh("tests/data/cmu_12_01_walk.bvh").skeleton.names


def _numbers(text: str) -> list[tuple[float, float]]:
    """Each number of a table row with the tolerance of its printing: one unit of its last digit,
    or 2% of a value printed in e-notation."""
    out = []
    for x in re.findall(r"-?\d+\.\d+(?:e-?\d+)?", text):
        v = float(x)
        out.append((v, 0.02 * abs(v) if "e" in x else 10.0 ** -len(x.split(".")[1])))
    return out


def test_table2_page_is_what_its_script_writes_now(tmp_path):
    """docs/table2.md (linked from README) is scripts/reproduce_table2.py's output on today's code,
    to its printed digits (it once stayed as an older version of the method left it: foot skating
    0.0008 where the code gave 0.0048)."""
    subprocess.run([sys.executable, str(ROOT / "scripts" / "reproduce_table2.py"), "--out", str(tmp_path)],
                   check=True, capture_output=True, timeout=300)
    fresh = (tmp_path / "table2.md").read_text().splitlines()
    shown = (ROOT / "docs" / "table2.md").read_text().splitlines()
    assert [r.split("|")[1] for r in fresh] == [r.split("|")[1] for r in shown]
    # the bone error is round-off (3.6e-15 here, 3.7e-15 on another CPU): both pages print the bound
    assert [r.split("|")[-2].strip() for r in fresh[2:]] == ["< 1e-12"] * (len(fresh) - 2)
    assert [r.split("|")[-2].strip() for r in shown[2:]] == ["< 1e-12"] * (len(shown) - 2)
    for a, b in zip(fresh, shown):
        x, y = _numbers(a), _numbers(b)
        assert len(x) == len(y), (a, b)
        assert all(abs(u - v) <= 1.0001 * tol for (u, _), (v, tol) in zip(x, y)), (a, b)


def test_sample_walk_figures_in_readme_are_the_reports(tmp_path):
    """The quick start's figures README quotes (distance error median, contact skating means, the
    method's and rotation copy's; the median the command prints) are those its report gives."""
    raw = (ROOT / "README.md").read_text()
    printed = re.search(r"distance error median (0\.\d+), bone error max", raw)
    assert printed, "README no longer quotes what the quick start prints"
    text = _prose(raw)
    m = re.search(r"distance error median ([\d.]+) against copy's ([\d.]+), contact skating ([\d.]+) against ([\d.]+)",
                  text)
    assert m, "README no longer quotes the sample walk's figures"
    report = tmp_path / "w.json"
    subprocess.run([sys.executable, "-m", "mocap_retarget", "retarget", str(ROOT / "data" / "table1_walk.bvh"), "-o",
                    str(tmp_path / "w.bvh"), "--scale", "legs=1.3", "--report", str(report)],
                   check=True, capture_output=True, timeout=300)
    r = json.loads(report.read_text())
    got = (r["summary"]["distance_error"]["median"], r["baseline"]["summary"]["distance_error"]["median"],
           r["summary"]["contact_skating"]["mean"], r["baseline"]["summary"]["contact_skating"]["mean"])
    for shown, value in zip(m.groups(), got):
        assert abs(float(shown) - value) <= 0.6e-4, (shown, value)
    assert abs(float(printed.group(1)) - got[0]) <= 0.6e-5, (printed.group(1), got[0])
    assert "bone error is round-off: below 1e-12" in raw and r["summary"]["bone_error"]["max"] < 1e-12


def test_readme_commands_write_under_out_and_out_is_ignored():
    """What README's commands write goes under ``out/`` (which git ignores), so following README
    leaves the checkout clean; docs/preview_walk.gif is the one page a command there regenerates."""
    written = []
    for page, argv in SHOWN:
        if page != "README.md":
            continue
        args = _strict_parser().parse_args(argv)
        for dest in ("output", "report", "plot", "out_dir"):
            value = getattr(args, dest, None)
            if value:
                written.append(value)
    assert written and all(w.startswith("out/") or w == "docs/preview_walk.gif" for w in written), written
    assert "out/" in (ROOT / ".gitignore").read_text().split()
    if shutil.which("git") and (ROOT / ".git").exists():
        r = subprocess.run(["git", "check-ignore", "-q", "out/addon.zip"], cwd=ROOT)
        assert r.returncode == 0
