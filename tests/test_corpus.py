"""The shared corpus of models with known answers, against every registered backend."""

import pytest

from corpus import CORPUS, REFUSALS
from conftest import backend_names, require_backend
from voxcegar.core.backend import ModelNotSupported
from voxcegar.core.result import Verdict, replay


@pytest.mark.parametrize("backend", backend_names())
@pytest.mark.parametrize("name,build,verdict,length", CORPUS, ids=[c[0] for c in CORPUS])
def test_corpus(backend, name, build, verdict, length):
    cls = require_backend(backend)
    model = build().validate()
    if backend in REFUSALS.get(name, ()):
        # a model this backend cannot represent: refused with the reason, never a verdict
        with pytest.raises(ModelNotSupported, match=r"\d"):
            cls().check(model, timeout=60)
        return
    res = cls().check(model, timeout=60)
    assert res.verdict is verdict, res.reason
    if verdict is Verdict.UNSAFE:
        cut = replay(model, res.trace)
        assert cut.length == res.trace.length, "the backend's trace violates earlier than it ends"
        if "shortest" in cls.capabilities:
            assert res.trace.length == length
    else:
        assert res.proof is not None


@pytest.mark.parametrize("backend", [b for b in backend_names() if b in ("nusmv", "nuxmv")])
@pytest.mark.parametrize("name,build,verdict,length", CORPUS, ids=[c[0] for c in CORPUS])
def test_corpus_as_words(backend, name, build, verdict, length):
    """The SMV backends write every non-negative state variable they can as a bit-vector word (word_min=2):
    the same answers and shortest lengths as the corpus states."""
    cls = require_backend(backend)
    model = build().validate()
    if backend in REFUSALS.get(name, ()):
        return
    res = cls(word_min=2).check(model, timeout=60)
    assert res.verdict is verdict, res.reason
    if verdict is Verdict.UNSAFE:
        cut = replay(model, res.trace)
        assert cut.length == res.trace.length
        if "shortest" in cls.capabilities:
            assert res.trace.length == length
    else:
        assert res.proof is not None


@pytest.mark.parametrize("name,build,verdict,length", CORPUS, ids=[c[0] for c in CORPUS])
def test_explicit_whole_graph_and_layered_search_give_the_same_trace(monkeypatch, name, build, verdict, length):
    """The explicit backend searches small state spaces layer by layer and larger ones whole (in C): both pick
    the same parents, so the same counterexample, step for step."""
    from voxcegar.backends.explicit import ExplicitBackend
    from voxcegar.core import explore
    if "explicit" in REFUSALS.get(name, ()):
        return
    model = build().validate()
    out = []
    # whole graph searched by scipy, whole graph in Python, layer by layer
    for scipy_from, whole_to in ((0, 1 << 23), (1 << 40, 1 << 23), (0, -1)):
        monkeypatch.setattr(explore, "WHOLE_GRAPH_SCIPY", scipy_from)
        monkeypatch.setattr(explore, "WHOLE_GRAPH_TRANSITIONS", whole_to)
        out.append(ExplicitBackend().check(model, timeout=60))
    assert all(r.verdict is verdict for r in out)
    if verdict is Verdict.UNSAFE:
        assert out[0].trace.steps == out[1].trace.steps == out[2].trace.steps and out[0].trace.length == length
