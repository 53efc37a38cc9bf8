"""The compiled (numba) fast paths of reading, writing and kinematics give what the numpy paths give."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared

from mocap_retarget.bvh import _fastio, format_values, parse_bvh, read_bvh
from mocap_retarget.bvh import reader as bvh
from mocap_retarget.core import _fastkin, kinematics
from mocap_retarget.errors import BVHError


@pytest.fixture
def compiled(monkeypatch):
    """Force the compiled paths (whatever the data size and whether numba was loaded before)."""
    monkeypatch.setattr(bvh, "_COMPILED_MIN_BYTES", 0)
    monkeypatch.setattr(kinematics, "_COMPILED_MIN_ITEMS", 0)


@pytest.fixture
def numpy_only(monkeypatch):
    monkeypatch.setattr(bvh, "_compiled", lambda n: None)
    monkeypatch.setattr(kinematics, "_compiled", lambda n: None)


def _frame_rows(path):
    text = path.read_bytes().decode("utf-8-sig").replace("\r\n", "\n").replace("\r", "\n")
    lines = text.split("\n")
    k = next(i for i, s in enumerate(lines) if s.strip().lower().startswith("frame time"))
    return [s for s in lines[k + 1:] if s.strip()]


def test_parser_equals_loadtxt_bit_for_bit(shared_file):
    rows = _frame_rows(shared_file)
    if not rows:
        pytest.skip("no frames")
    expected = np.loadtxt(rows, dtype=np.float64, ndmin=2, comments=None)
    got = _fastio.parse_rows(rows, expected.shape[1])
    assert got is not None
    assert got.shape == expected.shape
    assert np.array_equal(got.view(np.int64), expected.view(np.int64))


def test_read_same_motion_both_paths(shared_file, monkeypatch):
    monkeypatch.setattr(bvh, "_COMPILED_MIN_BYTES", 0)
    fast = read_bvh(shared_file)
    monkeypatch.setattr(bvh, "_compiled", lambda n: None)
    slow = read_bvh(shared_file)
    assert np.array_equal(fast.values.view(np.int64), slow.values.view(np.int64))
    assert fast.frame_time == slow.frame_time


TOKENS = ["0", "-0", "+3.", "-.5", "1.5", "1e5", "1E-05", "2.5e+3", "4.35", "0.1", "-0.000001", "1e-300",
          "123456789012345678", "0.12345678901234567890", "17.000000000000000001", "9007199254740993",
          "1e30", "1e-30", "-7.0000000000000000000000001e-3", "00012.5000", "5e22", "5e23", "1e-22", "1e-23"]


def test_parser_tokens_equal_float():
    rng = np.random.default_rng(5)
    toks = TOKENS + [repr(float(x)) for x in rng.normal(0, 100, 3000)] + \
        ["%.6f" % x for x in rng.normal(0, 100, 3000)] + ["%.17g" % x for x in rng.normal(0, 1e-3, 3000)] + \
        ["%.3e" % x for x in rng.normal(0, 1e4, 3000)]
    toks = toks[: len(toks) // 4 * 4]
    rows = ["\t".join(toks[i:i + 2]) + "  " + " ".join(toks[i + 2:i + 4]) + " " for i in range(0, len(toks), 4)]
    got = _fastio.parse_rows(rows, 4)
    expected = np.array([float(t) for t in toks]).reshape(-1, 4)
    assert got is not None and np.array_equal(got.view(np.int64), expected.view(np.int64))


@pytest.mark.parametrize("row", ["1 2 3", "1 2 3 4 5", "1 2 nan 4", "1 2 inf 4", "1 2 3 4\x0c", "1_0 2 3 4",
                                 "1 2 3 e5", "1 2 3 1e", "1 2 3 -", "1 2 3 4.4.4", "1,2 3 4 5", "1 2 3 0x10",
                                 "1 2 3 ５"])
def test_parser_leaves_the_unusual_to_numpy(row):
    assert _fastio.parse_rows(["1 2 3 4", row], 4) is None


BAD = {
    "count": ("1 2 3 4 5 6\n1 2 3 4 5\n", "frame has 5 values, expected 6"),
    "word": ("1 2 3 4 5 6\n1 2 x 4 5 6\n", "is not a number"),
    "nan": ("1 2 3 4 5 6\n1 2 nan 4 5 6\n", "not a finite number"),
    "overflow": ("1 2 3 4 5 6\n1 2 1e999 4 5 6\n", "not a finite number"),
}

HEAD = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tEnd Site
\t{
\t\tOFFSET 0 1 0
\t}
}
MOTION
Frames: 2
Frame Time: 0.04
"""


@pytest.mark.parametrize("case", sorted(BAD))
def test_errors_identical_on_both_paths(case, monkeypatch):
    body, words = BAD[case]
    messages = []
    for force in (True, False):
        monkeypatch.setattr(bvh, "_COMPILED_MIN_BYTES", 0 if force else 10**15)
        if not force:
            monkeypatch.setattr(bvh, "_compiled", lambda n: None)
        with pytest.raises(BVHError) as exc:
            parse_bvh(HEAD + body, "x.bvh", check_with_bvhio=False)
        messages.append(str(exc.value))
    assert messages[0] == messages[1]
    assert words in messages[0] and "x.bvh:15" in messages[0]


def _percent_format(values, precision):
    values = np.where(np.abs(values) < 0.5 * 10.0 ** -precision, 0.0, values)
    row = " ".join([f"%.{precision}f"] * values.shape[1]) + "\n"
    return "".join(row % tuple(r) for r in values.tolist())


@pytest.mark.parametrize("precision", [0, 1, 3, 6, 9])
def test_formatter_equals_percent_format(precision):
    rng = np.random.default_rng(precision)
    v = np.concatenate([rng.normal(0, 100, 30000), rng.normal(0, 1e-5, 3000), np.arange(-2000, 2000) / 128.0,
                        np.round(rng.normal(0, 100, 3000), 6), (np.arange(3000) + 0.5) / 10 ** precision,
                        rng.uniform(-1e5, 1e5, 3000), [0.0, -0.0, 1e-300, -1e-300, 5e-7, -5e-7, 0.5, 1.5, 2.5]])
    v = v[: len(v) // 3 * 3].reshape(-1, 3)
    cleaned = np.where(np.abs(v) < 0.5 * 10.0 ** -precision, 0.0, v)
    assert _fastio.format_rows(cleaned, precision) == _percent_format(v, precision)
    many = np.concatenate([cleaned] * 6)  # blocks of 21,845 rows: 5 blocks over 3 threads
    assert _fastio.format_rows(many, precision, n_jobs=3) == _percent_format(many, precision)


def test_format_values_both_paths(shared_file, monkeypatch):
    motion = read_bvh(shared_file)
    monkeypatch.setattr(bvh, "_COMPILED_MIN_BYTES", 0)
    fast = format_values(motion.values)
    monkeypatch.setattr(bvh, "_compiled", lambda n: None)
    assert fast == format_values(motion.values)


@pytest.mark.parametrize("precision", range(10))
def test_no_negative_zero_is_written(precision):
    half = 0.5 * 10.0 ** -precision
    v = np.array([[-half, half, -np.nextafter(half, 0), -np.nextafter(half, 1), -0.0]])
    text = format_values(v, precision)
    assert not any(t.lstrip("-").strip("0.") == "" and t.startswith("-") for t in text.split())
    zero = "0" if precision == 0 else "0." + "0" * precision
    expected = " ".join(zero if float(f"{x:.{precision}f}") == 0.0 else f"{x:.{precision}f}" for x in v[0])
    assert text == expected + "\n"
    assert format_values(parse_bvh_values(text), precision) == text  # read and written again


def parse_bvh_values(text):
    return np.array([[float(t) for t in text.split()]])


def test_formatter_declines_huge_values():
    assert _fastio.format_rows(np.array([[1e10, 1.0]]), 6) is None
    late = np.zeros((200_000, 3))
    late[-1, 1] = 1e10  # in the last block of a threaded run
    assert _fastio.format_rows(late, 6, n_jobs=2) is None
    assert _fastio.format_rows(np.array([[np.nan, 1.0]]), 6) is None
    assert format_values(np.array([[1e10, 1.0]])) == "10000000000.000000 1.000000\n"


@pytest.mark.parametrize("name", ["cmu_02_01_walk.bvh", "pybvh_test3_60j_mixed_orders.bvh", "bandai_bow_old_001.bvh"])
def test_kinematics_kernels_match_numpy(name, monkeypatch):
    motion = read_bvh(shared(name))
    sk = motion.skeleton
    monkeypatch.setattr(kinematics, "_compiled", lambda n: None)
    r0 = motion.local_rotations()
    t0 = motion.local_translations()
    w0, p0 = kinematics.forward_kinematics(sk.parents, r0, t0)
    monkeypatch.setattr(kinematics, "_compiled", lambda n: _fastkin)
    r1 = motion.local_rotations()
    w1, p1 = kinematics.forward_kinematics(sk.parents, r1, t0)
    scale = np.abs(p0).max()
    np.testing.assert_allclose(r1, r0, rtol=0, atol=1e-14)
    np.testing.assert_allclose(w1, w0, rtol=0, atol=1e-13)
    np.testing.assert_allclose(p1, p0, rtol=0, atol=1e-12 * scale)
    np.testing.assert_array_equal(kinematics.fk_positions(sk.parents, r1, t0), p1)
    np.testing.assert_allclose(_fastkin.matmul33(w0[:, 3], r0[:, 4]), w0[:, 3] @ r0[:, 4], rtol=0, atol=1e-14)
    np.testing.assert_allclose(_fastkin.matmul33(w0[:, 3], r0[:, 4], True),
                               np.swapaxes(w0[:, 3], -1, -2) @ r0[:, 4], rtol=0, atol=1e-14)


@pytest.mark.parametrize("variant", ["as is", "crlf", "blank lines", "trailing spaces", "cr only"])
def test_lean_reader_takes_frames_straight_from_the_bytes(variant, monkeypatch):
    """The frame lines are parsed from the file's bytes (no line list), with the values of the
    line-by-line path; LF/CRLF ends, blank lines and trailing blanks stay on the lean path, CR-only
    files go line by line."""
    raw = shared("cmu_02_01_walk.bvh").read_bytes().replace(b"\r\n", b"\n")
    head, body = raw.split(b"Frame Time:", 1)
    t_line, frames = body.split(b"\n", 1)
    edit = {"as is": lambda b: b, "crlf": lambda b: b.replace(b"\n", b"\r\n"),
            "blank lines": lambda b: b.replace(b"\n", b"\n \t\n", 40),
            "trailing spaces": lambda b: b.replace(b"\n", b"  \n") + b"\n\n  \n",
            "cr only": lambda b: b.replace(b"\n", b"\r")}[variant]
    data = edit(head + b"Frame Time:" + t_line + b"\n") + edit(frames)
    monkeypatch.setattr(bvh, "_COMPILED_MIN_BYTES", 0)
    calls = []
    line_by_line = bvh._parse_motion
    monkeypatch.setattr(bvh, "_parse_motion", lambda *a: calls.append(1) or line_by_line(*a))
    lean = parse_bvh(data, "x.bvh", check_with_bvhio=False)
    assert bool(calls) == (variant == "cr only")
    monkeypatch.setattr(bvh, "_parse_lean", lambda *a: None)
    slow = parse_bvh(data, "x.bvh", check_with_bvhio=False)
    assert np.array_equal(lean.values.view(np.int64), slow.values.view(np.int64))
    assert lean.values.shape == (343, 96) and lean.frame_time == slow.frame_time


@pytest.mark.parametrize("frames, sigma", [(300, 3.0), (9000, 12.0), (5000, 0.7), (10_001, 240.0)])
def test_smoothing_kernel_equals_numpy_loop(frames, sigma, monkeypatch):
    from mocap_retarget import _jit
    from mocap_retarget.core.filters import gaussian_smooth

    x = np.random.default_rng(3).normal(size=(frames, 7, 3))
    fast = gaussian_smooth(x, sigma)
    monkeypatch.setattr(_jit, "ready", lambda: False)
    slow = gaussian_smooth(x, sigma)
    assert np.array_equal(fast, slow)
