"""Mutation fuzzing of the BVH reader (issue #4): every mutated file either reads or fails with
a clean :class:`BVHError` (one line, starting with the file name); nothing else escapes and no
case hangs.

The mutations are deterministic (seeded) line and byte edits of the small shared files, of the
first frames of the larger ones and of the fixtures: delete, duplicate, swap or truncate lines,
flip, insert or delete bytes, insert tokens, cut the file anywhere. A hypothesis test adds
random token soups in the places a BVH file has structure.
"""

from __future__ import annotations

import random
import re
import signal
import time
from contextlib import contextmanager

import numpy as np
import pytest
from conftest import NOT_COPIED, TESTS, real_path

from mocap_retarget.bvh import parse_bvh
from mocap_retarget.errors import BVHError

PER_CASE_SECONDS = 2.0
N_FRAMES_KEPT = 50
CASES_PER_SOURCE = 130

SHARED_SOURCES = [
    "SYNTHETIC_pybvh_rotation_first_root.bvh", "bvhio_biovision_example.bvh", "xsens_style_test2_yxz.bvh",
    "bvhtoolbox_walk01_exp3.bvh", "cmu_02_01_walk.bvh", "cmu_12_01_walk.bvh", "bandai_bow_old_001.bvh",
    "pybvh_test3_60j_mixed_orders.bvh", "pymo_av_8walk_xyz.bvh",
]
FIXTURE_SOURCES = ["base_walk.bvh", "six_channels_child_moves.bvh", "cr_only.bvh", "tabs_blank_lines.bvh",
                   "single_joint.bvh", "zero_frames.bvh"]

TOKENS = [b"{", b"}", b"JOINT", b"ROOT", b"End Site", b"OFFSET", b"CHANNELS", b"CHANNELS 99", b"MOTION",
          b"Frames:", b"Frame Time:", b"HIERARCHY", b"nan", b"inf", b"-inf", b"1e999", b"-0", b"1e-400",
          b"0x1F", b"1_000", b"\xef\xbb\xbf", b"\r", b"\t", b"\n\n", b"\xff\xfe", b"\x00", b"\x1b[0m",
          b"\xc3\xa9", b"Xposition", b"Zrotation", b"Wrotation", b"99999999999999999999", b"-1", b"1.5.2",
          b"#", b"//", b"Site", b"End"]


class CaseTimeout(Exception):
    pass


@contextmanager
def time_limit(seconds: float):
    """Raise CaseTimeout if the block runs longer than ``seconds`` (SIGALRM, main thread)."""
    def handler(signum, frame):
        raise CaseTimeout()

    old = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _cut_frames(data: bytes, n: int) -> bytes:
    """The file with only its first ``n`` frame lines (``Frames:`` rewritten), bytes otherwise kept."""
    lines = data.splitlines(keepends=True)
    k = next((i for i, ln in enumerate(lines) if re.match(rb"\s*frames:", ln, re.IGNORECASE)), None)
    if k is None:
        return data
    t = next(i for i in range(k + 1, len(lines)) if lines[i].strip())
    rows = [i for i in range(t + 1, len(lines)) if lines[i].strip()]
    if len(rows) <= n:
        return data
    head = lines[:k] + [re.sub(rb"(?i)(frames:\s*)\d+", rb"\g<1>%d" % n, lines[k])] + lines[k + 1:t + 1]
    return b"".join(head + lines[t + 1:rows[n - 1] + 1])


def _sources() -> list[tuple[str, bytes]]:
    out = []
    for name in SHARED_SOURCES:
        p = real_path(name)
        if p is not None:
            out.append((name, _cut_frames(p.read_bytes(), N_FRAMES_KEPT)))
    for name in FIXTURE_SOURCES:
        out.append((name, _cut_frames((TESTS / "fixtures" / name).read_bytes(), N_FRAMES_KEPT)))
    return out


def mutate(data: bytes, rng: random.Random) -> tuple[str, bytes]:
    """One random mutation (or two) of ``data``; returns (description, mutated bytes)."""
    lines = data.splitlines(keepends=True)
    n = len(lines)
    kind = rng.choice(["delete", "duplicate", "swap", "truncate_line", "flip", "insert_byte", "delete_byte",
                       "insert_token", "replace_token", "cut", "cut_hierarchy", "double", "numbers"])
    if kind == "delete" and n > 1:
        i = rng.randrange(n)
        return f"delete line {i + 1}", b"".join(lines[:i] + lines[i + 1:])
    if kind == "duplicate":
        i = rng.randrange(n)
        return f"duplicate line {i + 1}", b"".join(lines[:i + 1] + lines[i:])
    if kind == "swap" and n > 1:
        i, j = rng.randrange(n), rng.randrange(n)
        lines[i], lines[j] = lines[j], lines[i]
        return f"swap lines {i + 1} and {j + 1}", b"".join(lines)
    if kind == "truncate_line":
        i = rng.randrange(n)
        cut = rng.randrange(len(lines[i]) + 1)
        return f"truncate line {i + 1} at {cut}", b"".join(lines[:i] + [lines[i][:cut]] + lines[i + 1:])
    if kind == "flip":
        b = bytearray(data)
        for _ in range(rng.choice([1, 1, 2, 8])):
            k = rng.randrange(len(b))
            b[k] ^= 1 << rng.randrange(8)
        return "flip bits", bytes(b)
    if kind == "insert_byte":
        k = rng.randrange(len(data) + 1)
        return f"insert byte at {k}", data[:k] + bytes([rng.randrange(256)]) + data[k:]
    if kind == "delete_byte":
        k = rng.randrange(len(data))
        return f"delete byte {k}", data[:k] + data[k + 1:]
    if kind == "insert_token":
        k = rng.randrange(len(data) + 1)
        tok = rng.choice(TOKENS)
        sep = rng.choice([b" ", b"\n", b""])
        return f"insert {tok!r} at {k}", data[:k] + sep + tok + sep + data[k:]
    if kind == "replace_token":
        spans = [m.span() for m in re.finditer(rb"\S+", data[:200_000])]
        a, b = rng.choice(spans)
        tok = rng.choice(TOKENS)
        return f"replace token at {a} by {tok!r}", data[:a] + tok + data[b:]
    if kind == "cut":
        k = rng.randrange(len(data) + 1)
        return f"cut at byte {k}", data[:k]
    if kind == "cut_hierarchy":
        m = data.find(b"MOTION")
        k = rng.randrange(max(m, 1))
        return f"cut at byte {k} (hierarchy)", data[:k]
    if kind == "double":
        return "file twice", data + data
    # numbers: rewrite one number of a random line into something odd
    i = rng.randrange(n)
    new = re.sub(rb"-?\d+\.?\d*(e[-+]?\d+)?", lambda m: rng.choice(TOKENS[12:20]) if rng.random() < 0.2 else m.group(0),
                 lines[i])
    return f"odd numbers in line {i + 1}", b"".join(lines[:i] + [new] + lines[i + 1:])


def _check(name: str, desc: str, data: bytes, check_with_bvhio: bool) -> str | None:
    """None if the case behaves; else a description of what went wrong."""
    label = f"fuzz/{name}"
    try:
        with time_limit(PER_CASE_SECONDS):
            motion = parse_bvh(data, label, check_with_bvhio=check_with_bvhio)
    except BVHError as exc:
        msg = str(exc)
        if "\n" in msg or "\r" in msg or not msg.startswith(label + ":"):
            return f"{name} [{desc}]: bad message {msg!r}"
        return None
    except CaseTimeout:
        return f"{name} [{desc}]: no answer within {PER_CASE_SECONDS} s"
    except Exception as exc:  # anything else is a bug in the reader
        return f"{name} [{desc}]: {type(exc).__name__}: {exc}"
    v = motion.values
    if v.shape != (motion.n_frames, motion.skeleton.n_channels) or not np.isfinite(v).all():
        return f"{name} [{desc}]: parsed values are not finite or have the wrong shape"
    if not (motion.frame_time > 0 and np.isfinite(motion.frame_time)):
        return f"{name} [{desc}]: frame time {motion.frame_time}"
    return None


SOURCES = _sources()


@pytest.mark.parametrize("index", range(len(SOURCES)), ids=[s[0] for s in SOURCES])
def test_mutations(index: int):
    name, data = SOURCES[index]
    assert parse_bvh(data, name).n_frames >= 0  # the unmutated source reads
    rng = random.Random(f"mocap_retarget-fuzz-{name}")
    failures = []
    t0 = time.perf_counter()
    for k in range(CASES_PER_SOURCE):
        desc, mutated = mutate(data, rng)
        if rng.random() < 0.3:
            d2, mutated = mutate(mutated, rng)
            desc += " + " + d2
        # bvhio checks the hierarchy of one case in four (it writes a temporary file: slower)
        problem = _check(name, desc, mutated, check_with_bvhio=(k % 4 == 0))
        if problem:
            failures.append(problem)
    assert not failures, f"{len(failures)} of {CASES_PER_SOURCE} cases misbehave:\n" + "\n".join(failures[:20])
    assert time.perf_counter() - t0 < 60


def test_enough_cases():
    """The suite runs at least 1000 fuzz cases, without the files kept out of the repository too;
    every real source but those is there (tests/data/)."""
    names = [name for name, _ in SOURCES]
    assert [n for n in SHARED_SOURCES if n not in names and n not in NOT_COPIED] == []
    copied = len([n for n in names if n not in NOT_COPIED])
    assert copied * CASES_PER_SOURCE >= 1000, copied


hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st

_SMALL = (TESTS / "fixtures" / "single_joint.bvh").read_bytes()
_PIECES = st.sampled_from([t.decode("latin-1") for t in TOKENS] + ["0", "1.0", " ", "\n", "Root", "3", "6"])


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(head=st.lists(_PIECES, max_size=30), at=st.integers(0, len(_SMALL)), cut=st.integers(0, len(_SMALL)))
def test_token_soup(head, at, cut):
    """Token soup spliced into a small file, then the file cut anywhere."""
    soup = " ".join(head).encode("latin-1")
    data = (_SMALL[:at] + soup + _SMALL[at:])[: max(cut, at + len(soup))]
    problem = _check("soup.bvh", f"soup {soup[:60]!r} at {at}", data, check_with_bvhio=True)
    assert problem is None, problem
