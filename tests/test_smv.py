"""The SMV backends: emitter, runner faults, trace parser, discovery, installer.

Real NuSMV runs wherever NuSMV is available (a skip otherwise, a failure under
CI=true). Fault cases use real processes: small fake checker scripts that sleep,
crash, exit 139 or print canned output. nuXmv is not available here: its paths
run against hand-written fixtures through a fake ``nuXmv`` script.
"""

from __future__ import annotations

import random
import re
import stat
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from voxcegar.core.errors import ModelError

from conftest import require_backend
from corpus import CORPUS, REFUSALS, counter_safe, counter_unsafe, input_unsafe, two_invariants_unsafe
from voxcegar.backends import nusmv_install, smv_emit
from voxcegar.backends.explicit import ExplicitBackend
from voxcegar.backends.smv import NuSMVBackend, NuXmvBackend, binary_version
from voxcegar.backends.smv_emit import emit
from voxcegar.backends.smv_run import run_checker
from voxcegar.backends.smv_trace import parse_output, to_trace
from voxcegar.core.model import (And, Binary, BoolType, Case, Const, IntType, Lookup, Model, Not, Or, Var,
                                 conj, disj)
from voxcegar.core.result import BackendError, Proof, Verdict, replay

FIX = Path(__file__).resolve().parent / "fixtures" / "smv"
HOSTILE = ["x; INVARSPEC TRUE -- ", "seg\nINVARSPEC NAME p := FALSE;", "evil_segment_7", "TRUE : esac -- sneaky"]


@pytest.fixture
def nusmv():
    return require_backend("nusmv")


def fake_checker(tmp_path: Path, name: str, body: str, banner: str = "NuSMV 2.5.4") -> Path:
    """An executable Python script standing in for a checker (a real process, not a mock)."""
    p = tmp_path / name
    p.write_text(f"#!{sys.executable}\nimport os, sys, time, signal\n"
                 f"if '-h' in sys.argv:\n    print('*** This is {banner} (compiled on fake)')\n    sys.exit(1)\n"
                 + body)
    p.chmod(p.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    return p


def both_agree(model: Model, nusmv_cls) -> None:
    ref = ExplicitBackend().check(model)
    got = nusmv_cls().check(model, timeout=120)
    assert got.verdict is ref.verdict, (got.reason, ref.reason)
    if ref.verdict is Verdict.UNSAFE:
        assert got.trace.length == ref.trace.length
        assert replay(model, got.trace).length == got.trace.length
    else:
        assert got.proof is Proof.BDD_FIXPOINT


# ------------------------------------------------------------------ emitter


def _hostile(model: Model) -> Model:
    model.name = HOSTILE[0]
    model.meta = {"segments": list(HOSTILE), "scenario": HOSTILE[1], "nested": {"k": HOSTILE[0]}}
    return model


EMITTABLE = [c for c in CORPUS if "nusmv" not in REFUSALS.get(c[0], ())]


def test_hostile_meta_never_emitted():
    for _, build, _, _ in EMITTABLE:
        text = emit(_hostile(build())).text
        for s in HOSTILE:
            assert s not in text
        assert "INVARSPEC TRUE" not in text


def test_hostile_meta_same_verdict(nusmv):
    for build in (counter_unsafe, counter_safe, input_unsafe):
        plain = nusmv().check(build().validate())
        hostile = nusmv().check(_hostile(build()).validate())
        assert hostile.verdict is plain.verdict
        if plain.trace is not None:
            assert hostile.trace.steps == plain.trace.steps


def _check_cases(text: str) -> None:
    """Every case ends with a TRUE branch; no '-' glued to an identifier."""
    body = "\n".join(line for line in text.splitlines() if not line.startswith("--"))
    stack: list[dict] = []
    for m in re.finditer(r"\bcase\b|\besac\b|;", body):
        tok = m.group(0)
        if tok == "case":
            stack.append({"at": m.end(), "last": ""})
        elif tok == ";" and stack:
            stack[-1]["last"] = body[stack[-1]["at"]:m.start()].strip()
            stack[-1]["at"] = m.end()
        elif tok == "esac":
            top = stack.pop()
            assert top["last"].startswith("TRUE :"), f"a case ends with {top['last']!r}"
    assert not stack
    assert not re.search(r"[A-Za-z0-9_)]-[^>-]|-[A-Za-z_]", body), "binary '-' without spaces"


def test_text_shape_corpus():
    for _, build, _, _ in EMITTABLE:
        em = emit(build())
        _check_cases(em.text)
        names = re.findall(r"^\s+([A-Za-z_][A-Za-z0-9_]*) (?::|:=)", em.text, re.M)
        assert all(re.match(r"^[vidchrp]_|^q_all$", n) for n in names), names


def pose_model(P: int = 300, R: int = 2, seed: int = 0, blocked: int = 1) -> Model:
    """A small copy of the encoder's shape: pose, probe offsets, run-length tables, boxes."""
    rng = random.Random(seed)
    pose = Var("pose")
    cx = []
    v = 20
    for _ in range(P):
        if rng.random() < 0.2:
            v = max(0, min(60, v + rng.choice((-1, 1))))
        cx.append(v)
    cy = [10 + (i // 37) % 5 for i in range(P)]
    ends = sorted(rng.sample(range(10, P - 1), 4))
    nxt = Case(tuple((pose.eq(e), Const(rng.randrange(0, e))) for e in ends[:3]) +
               ((pose.eq(P - 1), Const(P - 1)),), pose + 1)
    boxes = []
    for _ in range(blocked):
        x0, y0 = rng.randrange(0, 60), rng.randrange(8, 16)
        boxes.append(conj([Var("vx").ge(x0), Var("vx").le(x0 + 1), Var("vy").ge(y0), Var("vy").le(y0)]))
    defines = {
        "cx": Lookup(tuple(cx), pose, cx[0]), "cy": Lookup(tuple(cy), pose, cy[0]),
        "vx": Var("cx") + Var("ox"), "vy": Var("cy") + Var("oy"),
        "gx": Lookup(tuple((i - R) * (i - R) for i in range(2 * R + 1)), Var("ox") + R, 99),
        "reach": (Var("gx") + Lookup(tuple((i - R) * (i - R) for i in range(2 * R + 1)), Var("oy") + R, 99)).le(R * R),
        "solid": disj(boxes),
    }
    return Model("pose", {"pose": IntType(0, P - 1)}, inputs={"ox": IntType(-R, R), "oy": IntType(-R, R)},
                 defines=defines, init={"pose": (Const(0),)}, next={"pose": (nxt, Case(((pose.eq(P - 1), pose),), pose + 1))},
                 invariants={"no_collision": Not(And((Var("reach"), Var("solid"))))}).validate()


def test_lookup_is_compact():
    P = 1000
    table = tuple(i // 9 for i in range(P))  # 112 runs
    m = Model("t", {"p": IntType(0, P - 1)}, defines={"c": Lookup(table, Var("p"), 0)},
              init={"p": (Const(0),)}, next={"p": (Case(((Var("p").eq(P - 1), Const(0)),), Var("p") + 1),)},
              invariants={"ok": Var("c").le(200)}).validate()
    text = emit(m).text
    assert len(text) < 12_000
    for case in re.findall(r"\(case .*?esac\)", text):
        assert case.count(" : ") <= smv_emit.LOOKUP_FANOUT
    _check_cases(text)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_pose_models_agree_with_explicit(nusmv, seed):
    both_agree(pose_model(seed=seed, blocked=1 + seed * 3), nusmv)


def test_lookup_defaults_and_negative_index(nusmv):
    x = Var("x")
    table = (5, 5, 5, 1, 1, 7, 7, 7, 7, 2)
    m = Model("neg", {"x": IntType(-4, 13)}, init={"x": (Const(-4),)},
              defines={"t": Lookup(table, x - 1, -3)},
              next={"x": (Case(((x.eq(13), x),), x + 1),)},
              invariants={"not_two": Var("t").ne(2), "not_m3_at_13": Not(And((x.eq(13), Var("t").eq(-3))))}).validate()
    both_agree(m, nusmv)


def test_huge_or_and_long_case(nusmv):
    p, d, e = Var("p"), Var("d"), Var("e")
    terms = [And((p.eq(i % 40), d.eq((i * 7) % 61), e.eq(i % 59))) for i in range(0, 4000, 2)]
    m = Model("big", {"p": IntType(0, 40)}, inputs={"d": IntType(0, 60), "e": IntType(0, 60)},
              defines={"bad": Or(tuple(terms)), "jump": Case(tuple((p.eq(i), Const(i + 3)) for i in range(0, 36)) +
                                                            tuple((p.eq(i % 30), p) for i in range(120)), p + 1)},
              init={"p": (Const(0),)}, next={"p": (Case(((p.ge(37), p),), Var("jump")),)},
              invariants={"never": Not(And((Var("bad"), p.ge(30))))}).validate()
    text = emit(m).text
    assert max(line.count("|") for line in text.splitlines()) <= smv_emit.CHUNK
    both_agree(m, nusmv)


def test_long_case_is_a_shallow_tree(nusmv):
    # 4 100 first-match branches (overlapping conditions: order matters); a chain of helper
    # defines this long would be as deep for NuSMV's flattener as a flat case
    p, a = Var("p"), Var("a")
    n = 4100
    branches = tuple((a.le(i), Const(i % 7)) for i in range(0, n))
    m = Model("longcase", {"p": IntType(0, 3)}, inputs={"a": IntType(0, n)},
              defines={"v": Case(branches, Const(9))},
              init={"p": (Const(0),)}, next={"p": (Case(((p.eq(3), p),), p + 1),)},
              invariants={"not_nine": Or((Var("v").ne(9), p.lt(2)))}).validate()
    text = emit(m).text
    assert max(len(line) for line in text.splitlines()) < 5000
    both_agree(m, nusmv)


def test_next_reads_input(nusmv):
    # p += d (d in 0..1 free); p = 3 first at step 3 -> length 4. (The explicit backend fails
    # on this model shape at the moment, so the answer is checked by hand here.)
    p, d = Var("p"), Var("d")
    m = Model("nin", {"p": IntType(0, 5)}, inputs={"d": IntType(0, 1)}, init={"p": (Const(0),)},
              next={"p": (Case(((p.lt(5), p + d),), p),)}, invariants={"ok": p.ne(3)}).validate()
    res = nusmv().check(m)
    assert res.verdict is Verdict.UNSAFE and res.trace.length == 4
    assert [s["d"] for s in res.trace.steps[:3]] == [1, 1, 1]


def test_bool_int_coercion(nusmv):
    f, x = Var("f"), Var("x")
    m = Model("coerce", {"f": BoolType(), "x": IntType(0, 9)},
              defines={"n": Binary("+", f, Const(1)), "b": Binary("=", f, Const(1))},
              init={"f": (Const(0), Const(1)), "x": (Const(0),)},
              next={"f": (Not(f),), "x": (Case(((x.lt(9), x + Var("n")),), x),)},
              invariants={"ok": Or((x.ne(5), Not(Var("b"))))}).validate()
    both_agree(m, nusmv)


def test_reachable_out_of_range_is_an_error(nusmv):
    x = Var("x")
    m = Model("oor", {"x": IntType(0, 5)}, init={"x": (Const(0),)}, next={"x": (x + 1,)},
              invariants={"ok": x.le(5)}).validate()
    with pytest.raises(ModelError, match="outside 0..5"):  # one error for every backend
        nusmv().check(m)


def test_unreachable_out_of_range_is_fine(nusmv):
    x = Var("x")
    # x = 3..5 are unreachable; the successor 6 of 5 would be out of range (NuSMV alone refuses that)
    m = Model("oor2", {"x": IntType(0, 5)}, init={"x": (Const(0),)},
              next={"x": (Case(((x.eq(2), Const(0)),), x + 1),)}, invariants={"ok": x.ne(4)}).validate()
    both_agree(m, nusmv)


# ------------------------------------------------------------------ real encoder models


def test_encoder_model_agrees(nusmv):
    from voxcegar.core import plugins
    from voxcegar.core.abstraction import Abstraction
    from voxcegar.core.encode import AbstractionView, build_model
    from voxcegar.core.loop import load_problem
    scen = Path(__file__).resolve().parents[1] / "examples" / "pick_and_place" / "collision.toml"
    problem = load_problem(scen, 16)
    for enc in ("boxes", "flat"):
        view = AbstractionView(Abstraction(problem.grid, 4), problem.envelope)
        model = build_model(problem.graph, problem.stencil, view, plugins.get_encoding(enc)())
        both_agree(model, nusmv)


# ------------------------------------------------------------------ runner faults


def test_timeout_gives_unknown(tmp_path, monkeypatch):
    fake = fake_checker(tmp_path, "NuSMV", "time.sleep(60)\n")
    monkeypatch.setenv("VOXCEGAR_NUSMV", str(fake))
    t0 = time.perf_counter()
    res = NuSMVBackend().check(counter_unsafe(), timeout=1.0)
    assert time.perf_counter() - t0 < 10
    assert res.verdict is Verdict.UNKNOWN and "timeout" in res.reason


def test_real_nusmv_timeout(nusmv):
    # a model NuSMV needs well over a second for: a 2-input product with a long chain
    a, b = Var("a"), Var("b")
    n = 1 << 14
    m = Model("slow", {"a": IntType(0, n - 1), "b": IntType(0, n - 1)},
              init={"a": (Const(0),), "b": (Const(0),)},
              next={"a": (Binary("mod", a + 1, Const(n)),), "b": (Binary("mod", b + a, Const(n)),)},
              invariants={"ok": Binary("mod", a * 3 + b * 5, Const(7919)).ne(7918)}).validate()
    res = nusmv().check(m, timeout=0.5)
    assert res.verdict is Verdict.UNKNOWN and "timeout" in res.reason


def test_exit_139_is_backend_error(tmp_path, monkeypatch):
    fake = fake_checker(tmp_path, "NuSMV", "print('partial output before the crash')\nsys.exit(139)\n")
    monkeypatch.setenv("VOXCEGAR_NUSMV", str(fake))
    with pytest.raises(BackendError, match="exited with status 139") as exc:
        NuSMVBackend().check(counter_unsafe())
    assert "partial output before the crash" in str(exc.value)


def test_killed_by_signal_is_backend_error(tmp_path, monkeypatch):
    fake = fake_checker(tmp_path, "NuSMV", "sys.stdout.flush()\nos.kill(os.getpid(), signal.SIGSEGV)\n")
    monkeypatch.setenv("VOXCEGAR_NUSMV", str(fake))
    with pytest.raises(BackendError, match="signal 11"):
        NuSMVBackend().check(counter_unsafe())


def test_unparsable_output_is_backend_error(tmp_path, monkeypatch):
    fake = fake_checker(tmp_path, "NuSMV", "print('hello, this is not a verdict')\n")
    monkeypatch.setenv("VOXCEGAR_NUSMV", str(fake))
    with pytest.raises(BackendError, match="expected one result") as exc:
        NuSMVBackend().check(counter_unsafe())
    assert "not a verdict" in str(exc.value)


def test_stdin_is_dev_null_and_no_shell(tmp_path, monkeypatch):
    fake = fake_checker(tmp_path, "NuSMV",
                        "assert os.path.realpath('/proc/self/fd/0') == '/dev/null', os.path.realpath('/proc/self/fd/0')\n"
                        "assert sys.argv[1:3] == ['-int', '-source'], sys.argv\n"
                        "lines = open(sys.argv[3]).read().splitlines()\n"
                        "assert lines[0] == 'set on_failure_script_quits 1', lines\n"
                        "print('-- invariant x  is true')\n")
    monkeypatch.setenv("VOXCEGAR_NUSMV", str(fake))
    assert NuSMVBackend().check(counter_safe()).verdict is Verdict.SAFE


def test_real_syntax_error_and_failed_command(nusmv):
    path, _ = nusmv.find_binary()
    with pytest.raises(BackendError, match="syntax error"):
        run_checker(path, "MODULE main\nVAR x : 0..3;\nASSIGN next(x) := x + ;\n", ["go"])
    with pytest.raises(BackendError, match="exited with status"):
        run_checker(path, emit(counter_safe()).text, ["go", "check_invar -P p_no_such_property"])


def test_keep_files(nusmv):
    res = nusmv(keep_files=True).check(counter_unsafe())
    d = Path(res.stats["files"])
    try:
        assert (d / "model.smv").read_text() == emit(counter_unsafe()).text
        assert (d / "stdout.txt").exists()
    finally:
        import shutil
        shutil.rmtree(d)
    res = nusmv().check(counter_unsafe())
    assert "files" not in res.stats
    assert res.stats["model_bytes"] == len(emit(counter_unsafe()).text) and res.stats["checker_seconds"] > 0


def test_peak_memory_is_the_checkers_own(nusmv):
    # NuSMV's peak resident set (VmHWM sampled from /proc) is a few MB: more than nothing, and
    # less than this Python process's own peak, which wait4's ru_maxrss of the child would include
    import resource
    res = nusmv().check(pose_model(P=300))
    parent_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    assert 1.0 <= res.stats["peak_memory_mb"] < parent_mb, (res.stats, parent_mb)


# ------------------------------------------------------------------ trace parser


def test_parse_real_ivar_loop_fixture():
    results, traces = parse_output((FIX / "nusmv_ivar_loop.out").read_text())
    assert [r.status for r in results] == ["false", "false"]
    t1, t2 = results[0].trace, results[1].trace
    assert [s["v_x"] for s in t1.states] == ["0", "1", "2"]
    assert all(s["v_b"] == "FALSE" for s in t1.states)        # carried forward
    assert t1.inputs[1] == {"i_d": "1"} and t1.inputs[2] == {"i_d": "1"}  # empty block = unchanged
    assert t2.loop_start == 4 and len(t2.states) == 6
    assert traces[1].states == t1.states                        # show_traces -v prints the same trace
    m = Model("ivar", {"x": IntType(0, 3), "b": BoolType()}, inputs={"d": IntType(0, 1)},
              init={"x": (Const(0),), "b": (Const(False),)},
              next={"x": (Case(((Var("x").lt(3), Var("x") + Var("d")),), Const(0)),), "b": (Var("b"),)},
              invariants={"a": Var("x").lt(2)}).validate()
    tr = to_trace(t1, m, {"v_x": "x", "v_b": "b"}, {"i_d": "d"}, "a")
    assert [s["x"] for s in tr.steps] == [0, 1, 2] and [s["d"] for s in tr.steps] == [1, 1, 0]
    assert replay(m, tr).length == 3


@pytest.mark.parametrize("name,build", [("input_unsafe", input_unsafe),
                                        ("two_invariants_unsafe", two_invariants_unsafe)])
def test_parse_real_emitted_fixture(name, build):
    model = build().validate()
    em = emit(model)
    assert em.text == (FIX / f"{name}.smv").read_text(), "emitter output changed: recapture the fixture"
    results, _ = parse_output((FIX / f"nusmv_{name}.out").read_text())
    assert len(results) == 1 and results[0].status == "false"
    tr = to_trace(results[0].trace, model, em.state, em.inputs, next(iter(model.invariants)))
    bad = [n for n, e in model.invariants.items()
           if not bool(__import__("voxcegar.core.model", fromlist=["evaluate"]).evaluate(
               e, {k: np.int64(v) for k, v in tr.steps[-1].items()}, model))]
    tr.invariant = bad[0]
    assert replay(model, tr).length == tr.length


def test_parse_real_true_fixture():
    results, _ = parse_output((FIX / "nusmv_counter_safe.out").read_text())
    assert [r.status for r in results] == ["true"]


def test_parse_nuxmv_fixtures():
    results, _ = parse_output((FIX / "nuxmv_ic3_counter_unsafe.out").read_text())
    assert len(results) == 1 and [s["v_x"] for s in results[0].trace.states] == [str(i) for i in range(8)]
    results, _ = parse_output((FIX / "nuxmv_ic3_input_unsafe.out").read_text())
    t = results[0].trace
    assert [s["i_d"] for s in t.states] == ["1", "-2", "-2", "-2", "0", "2"]
    assert all(b == {} for b in t.inputs)
    assert parse_output((FIX / "nuxmv_bmc_no_bound.out").read_text())[0][0].bound == 30
    assert parse_output((FIX / "nuxmv_unknown.out").read_text())[0][0].status == "unknown"
    assert parse_output((FIX / "nuxmv_ic3_true.out").read_text())[0][0].status == "true"


# ------------------------------------------------------------------ nuXmv through a fake binary


def _fake_nuxmv(tmp_path: Path, fixture: str) -> Path:
    return fake_checker(tmp_path, "nuXmv",
                        "cmds = open(sys.argv[3]).read()\n"
                        "open(os.environ['FAKE_LOG'], 'w').write(cmds)\n"
                        f"print(open({str(FIX / fixture)!r}).read())\n", banner="nuXmv 2.0.0")


@pytest.mark.parametrize("engine,fixture,build,verdict,needle", [
    ("ic3", "nuxmv_ic3_counter_unsafe.out", counter_unsafe, Verdict.UNSAFE, "check_invar_ic3 -P q_all"),
    ("ic3", "nuxmv_ic3_input_unsafe.out", input_unsafe, Verdict.UNSAFE, "build_boolean_model"),
    ("ic3", "nuxmv_ic3_true.out", counter_safe, Verdict.SAFE, "check_invar_ic3"),
    ("bdd", "nuxmv_ic3_true.out", counter_safe, Verdict.SAFE, "check_invar -P q_all"),
    ("bmc", "nuxmv_ic3_true.out", counter_safe, Verdict.UNKNOWN, "check_invar_bmc"),
    ("bmc", "nuxmv_bmc_no_bound.out", counter_safe, Verdict.UNKNOWN, "-k 30"),
    ("ic3", "nuxmv_unknown.out", counter_safe, Verdict.UNKNOWN, "check_invar_ic3"),
])
def test_nuxmv_on_fixtures(tmp_path, monkeypatch, engine, fixture, build, verdict, needle):
    monkeypatch.setenv("VOXCEGAR_NUXMV", str(_fake_nuxmv(tmp_path, fixture)))
    monkeypatch.setenv("FAKE_LOG", str(tmp_path / "cmds"))
    ok, detail = NuXmvBackend.availability()
    assert ok and "nuXmv 2.0.0" in detail
    model = build().validate()
    res = NuXmvBackend(engine=engine).check(model)
    assert res.verdict is verdict
    assert needle in (tmp_path / "cmds").read_text()
    if verdict is Verdict.SAFE:
        assert res.proof is (Proof.IC3 if engine == "ic3" else Proof.BDD_FIXPOINT)
    if verdict is Verdict.UNSAFE:
        assert replay(model, res.trace).length == res.trace.length


def test_nuxmv_bad_engine():
    with pytest.raises(ValueError, match="engine"):
        NuXmvBackend(engine="sat")


# ------------------------------------------------------------------ discovery


def test_discovery_env_var(tmp_path, monkeypatch):
    fake = fake_checker(tmp_path, "mychecker", "")
    monkeypatch.setenv("VOXCEGAR_NUSMV", str(fake))
    ok, detail = NuSMVBackend.availability()
    assert ok and str(fake) in detail and "NuSMV 2.5.4" in detail and "VOXCEGAR_NUSMV" in detail
    monkeypatch.setenv("VOXCEGAR_NUSMV", str(tmp_path / "missing"))
    ok, detail = NuSMVBackend.availability()
    assert not ok and "VOXCEGAR_NUSMV" in detail and "not an executable" in detail


def test_discovery_path_then_install_location(tmp_path, monkeypatch):
    monkeypatch.delenv("VOXCEGAR_NUSMV", raising=False)
    bindir = tmp_path / "path"
    bindir.mkdir()
    fake_checker(bindir, "NuSMV", "")
    home = tmp_path / "home"
    monkeypatch.setenv("VOXCEGAR_HOME", str(home))
    monkeypatch.setenv("PATH", str(bindir))
    assert NuSMVBackend.find_binary() == (str(bindir / "NuSMV"), "PATH")
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    path, why = NuSMVBackend.find_binary()
    assert path is None and "voxcegar install nusmv" in why and str(home) in why
    (home / "bin").mkdir(parents=True)
    fake_checker(home / "bin", "NuSMV", "")
    assert NuSMVBackend.find_binary() == (str(home / "bin" / "NuSMV"), "install location")
    assert NuSMVBackend.availability()[0]


def test_discovery_nuxmv(tmp_path, monkeypatch):
    monkeypatch.delenv("VOXCEGAR_NUXMV", raising=False)
    bindir = tmp_path / "path"
    bindir.mkdir()
    monkeypatch.setenv("PATH", str(bindir))
    assert not NuXmvBackend.availability()[0]
    fake_checker(bindir, "nuxmv", "", banner="nuXmv 2.0.0")
    ok, detail = NuXmvBackend.availability()
    assert ok and "nuxmv" in detail
    monkeypatch.setenv("VOXCEGAR_NUXMV", str(fake_checker(tmp_path, "NuSMV", "")))
    ok, detail = NuXmvBackend.availability()
    assert not ok and "not nuXmv" in detail


def test_version_of_real_binary(nusmv):
    path, _ = nusmv.find_binary()
    assert binary_version(path) == (True, "NuSMV 2.5.4")


# ------------------------------------------------------------------ installer


def test_install_idempotent(tmp_path):
    home = tmp_path / "home"
    (home / "bin").mkdir(parents=True)
    fake_checker(home / "bin", "NuSMV", "")
    said: list[str] = []
    t0 = time.perf_counter()
    assert nusmv_install.install_nusmv(home=home, progress=said.append) == home / "bin" / "NuSMV"
    assert time.perf_counter() - t0 < 0.5
    assert said == [f"NuSMV already installed at {home / 'bin' / 'NuSMV'}"]
    assert not (home / "cache").exists()  # nothing fetched, nothing built


def test_install_real_second_call_is_fast(nusmv):
    path, how = nusmv.find_binary()
    if how != "install location":
        from conftest import missing
        missing(f"NuSMV found via {how}, not the install location (.ci/run installs it there)")
    t0 = time.perf_counter()
    assert str(nusmv_install.install_nusmv(progress=lambda _m: None)) == path
    assert time.perf_counter() - t0 < 0.5


def test_install_reports_missing_tools(tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    with pytest.raises(nusmv_install.InstallError) as exc:
        nusmv_install.install_nusmv(home=tmp_path / "home", progress=lambda _m: None)
    msg = str(exc.value)
    for tool in ("gcc", "make", "bison", "flex"):
        assert tool in msg
    assert "apt-get install bison flex" in msg


def test_install_default_home(monkeypatch, tmp_path):
    monkeypatch.setenv("VOXCEGAR_HOME", str(tmp_path))
    assert nusmv_install.installed_binary() == tmp_path / "bin" / "NuSMV"
    monkeypatch.delenv("VOXCEGAR_HOME")
    assert nusmv_install.installed_binary() == Path.home() / ".cache" / "voxcegar" / "bin" / "NuSMV"


# ------------------------------------------------------------------ 32-bit fitting (smv_fit)

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from voxcegar.backends.smv_fit import LIMIT, fit_model  # noqa: E402
from voxcegar.core.backend import ModelNotSupported  # noqa: E402
from voxcegar.core.model import Bounds, EnumType, Ite, Neg, evaluate  # noqa: E402

_BIGS = [0, 1, -1, 7, 2**31 - 1, 2**31, -2**31, -2**31 - 1, 3 * 10**9, -3 * 10**9, 10**12, -10**12]
_P, _D = Var("p"), Var("d")


def _ints(depth: int = 3):
    leaf = st.one_of(st.sampled_from([_P, _D]), st.sampled_from(_BIGS).map(Const))
    if depth == 0:
        return leaf
    sub = _ints(depth - 1)
    return st.one_of(
        leaf,
        st.tuples(st.sampled_from(["+", "-"]), sub, sub).map(lambda t: Binary(t[0], t[1], t[2])),
        sub.map(Neg),
        st.tuples(sub, st.sampled_from([-3, 2, 1000, 10**9])).map(lambda t: Binary("*", t[0], Const(t[1]))),
        st.tuples(sub, sub, sub, sub).map(lambda t: Ite(t[0].lt(t[1]), t[2], t[3])),
        st.tuples(st.lists(st.sampled_from(_BIGS), min_size=1, max_size=6), sub, st.sampled_from(_BIGS))
          .map(lambda t: Lookup(tuple(t[0]), t[1], t[2])),
    )


def _cmp():
    return st.tuples(st.sampled_from(["=", "!=", "<", "<=", ">", ">="]), _ints(), _ints()).map(
        lambda t: Binary(t[0], t[1], t[2]))


def _grid_model(inv) -> Model:
    return Model("fit", {"p": IntType(0, 7)}, inputs={"d": IntType(-3, 3)}, init={"p": (Const(0),)},
                 next={"p": (Ite(_P.lt(7), _P + 1, _P),)}, invariants={"inv": inv})


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_cmp())
def test_fitting_keeps_every_comparison_and_fits(inv):
    # the fitted invariant has the same truth value as the original on every valuation, by the
    # reference evaluator, and every node of the fitted model is within 32 bits -- or the model
    # is refused with the reason
    model = _grid_model(inv).validate()
    # the reference evaluator computes in int64: only models whose every value fits it are a reference
    from hypothesis import assume
    from voxcegar.core.model import children as _children
    bounds, todo = Bounds(model), [inv]
    while todo:
        x = todo.pop()
        lo, hi = bounds(x)
        assume(-2**62 < lo and hi < 2**62)
        todo.extend(_children(x))
    try:
        fitted = fit_model(model)
    except ModelNotSupported as exc:
        assert "32-bit" in str(exc)
        return
    out = fitted.model
    assert not fitted.offsets
    b = Bounds(out)
    stack = list(out.invariants.values()) + list(out.defines.values())
    while stack:
        x = stack.pop()
        lo, hi = b(x)
        assert -LIMIT <= lo and hi <= LIMIT, (x, lo, hi)
        from voxcegar.core.model import children
        stack.extend(children(x))
    p, d = np.meshgrid(np.arange(0, 8), np.arange(-3, 4), indexing="ij")
    env = {"p": p.ravel().astype(np.int64), "d": d.ravel().astype(np.int64)}
    want = np.broadcast_to(evaluate(model.invariants["inv"], env, model), p.size)
    got = np.broadcast_to(evaluate(out.invariants["inv"], env, out), p.size)
    assert (want == got).all()


def test_fitting_leaves_a_model_that_fits_untouched():
    m = counter_unsafe()
    assert fit_model(m).model is m


@pytest.mark.parametrize("model,needle", [
    # x * y of two values that do not fit: no exact 32-bit form
    (Model("mul", {"x": IntType(0, 3 * 10**9)}, init={"x": (Const(0),)}, next={"x": (Var("x"),)},
           invariants={"ok": (Var("x") * Var("x")).ne(5)}), "3000000001 values"),
    (Model("mul2", {"x": IntType(0, 5)}, defines={"y": Lookup((3 * 10**9, 1), Var("x"), 0)},
           init={"x": (Const(0),)}, next={"x": (Var("x"),)},
           invariants={"ok": (Var("y") * Var("y")).ne(5)}), "'*'"),
    (Model("wide", {"x": IntType(-2**40, 2**40)}, init={"x": (Const(0),)}, next={"x": (Var("x"),)},
           invariants={"ok": Var("x").ne(5)}), "-1099511627776..1099511627776"),
])
def test_fitting_refuses_with_the_value(model, needle):
    with pytest.raises(ModelNotSupported, match="32-bit") as exc:
        fit_model(model.validate())
    assert needle in str(exc.value)


def test_single_valued_state_variable_is_declared_with_two_values(nusmv):
    m = Model("one", {"s": IntType(5, 5), "e": EnumType(("only",)), "x": IntType(0, 3)},
              init={"s": (Const(5),), "e": (Const(0),), "x": (Const(0),)},
              next={"s": (Var("s"),), "e": (Var("e"),), "x": (Ite(Var("x").lt(3), Var("x") + 1, Var("x")),)},
              invariants={"ok": (Var("s") + Var("x") + Var("e")).ne(8)})
    text = emit(m).text
    assert "v_s : 5..6;" in text and "v_e : 0..1;" in text
    both_agree(m, nusmv)  # x = 3 at step 3: the trace keeps s = 5, e = 0
    assert all(st["s"] == 5 and st["e"] == 0 for st in nusmv().check(m).trace.steps)


def test_values_at_the_32_bit_edge_agree_with_explicit(nusmv):
    # the emitter's own text is fed to NuSMV: a lookup over the edge values, compared to inputs
    table = (2**31 - 1, -2**31 + 1, 2**31, -2**31, 3 * 10**9, 0)
    m = Model("edge", {"p": IntType(0, 5)}, inputs={"d": IntType(-2, 2)},
              defines={"v": Lookup(table, _P, 0)}, init={"p": (Const(0),)},
              next={"p": (Ite(_P.lt(5), _P + 1, _P),)},
              invariants={"ok": (Var("v") + _D).ne(2**31 + 2)})
    both_agree(m, nusmv)  # 2**31 + 2 = table[2] + 2 first at p = 2 (table[0] + 2 is 2**31 + 1) -> length 3
    assert nusmv().check(m).trace.length == 3


def _long_walk(bad: int) -> Model:
    """A walk over 0..5000 that starts at 0 or 10 and moves +1 or +3 (or, from 4990 on, stays), with an input
    that the bad state reads (4321 first at step 1437 from 10 by +3 steps; 7 at step 3 from 0: 3 + 3 + 1): large enough to be written as words, with INIT and TRANS disjunctions."""
    p, d = Var("p"), Var("d")
    return Model("long_walk", {"p": IntType(0, 5000)}, inputs={"d": IntType(0, 1)},
                 init={"p": (Const(0), Const(10))},
                 next={"p": (Ite(p.lt(4990), p + 1, p), Ite(p.lt(4990), p + 3, p))},
                 invariants={"not_bad": Not(And((p.eq(bad), d.eq(1))))})


@pytest.mark.parametrize("bad,length", [(4321, 1438), (7, 4), (4999, None)])
def test_words_answer_as_the_explicit_search(bad, length):
    """The word encoding (a 5,001-value variable) gives the verdict and the shortest length that the explicit
    backend finds; 4999 is unreachable (the walk stops at 4990..4992)."""
    cls = require_backend("nusmv")
    model = _long_walk(bad).validate()
    text = emit(model).text
    assert "v_p : unsigned word[14];" in text and "TRANS " in text and "INIT " in text
    ref = ExplicitBackend().check(model, timeout=60)
    res = cls().check(model, timeout=60)
    assert res.verdict is ref.verdict
    if length is None:
        assert res.verdict is Verdict.SAFE
    else:
        assert ref.trace.length == res.trace.length == length
        assert replay(model, res.trace).length == length


def test_emit_needs_a_deep_stack_only_while_it_emits():
    """A successor chain thousands of Ites deep is emitted (the emitter recurses on it), and the interpreter's
    recursion limit is the caller's again afterwards (no backend call leaves process state changed)."""
    p = Var("p")
    chain = p + 1
    for i in range(3000):  # nested, not a flat Case: the tree is 3,000 deep
        chain = Ite(p.eq(i % 50), Const(i % 50), chain)
    m = Model("deep", {"p": IntType(0, 60)}, init={"p": (Const(0),)},
              next={"p": (Ite(p.lt(59), chain, p),)}, invariants={"ok": p.le(60)}).validate()
    before = sys.getrecursionlimit()
    assert before < smv_emit.EMIT_RECURSION
    assert "MODULE main" in emit(m).text
    assert sys.getrecursionlimit() == before
