"""The realtime decoder on mixture states with a dimension mask: each
component's masked marginal, log-sum-exp over the components, as the
offline Viterbi scores the same dimensions."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from gaitkit.decode.network import alternating, free_loop
from gaitkit.decode.online import OnlineDecoder
from gaitkit.decode.viterbi import StateScorer, decode
from gaitkit.hmm import HMM, Gaussian, Mixture, ModelSet, Options, State, Stream, marginal
from gaitkit.htk.mmf import read_mmf

from decode_stubs import sample_alternating, stub_model_set

SEED = 1717


def mixture_model_set(rng, n_mix, dim, full, n_frames):
    """Stub models whose every state has `n_mix` components with unequal
    weights and moved means (component 0 is the stub's Gaussian), and
    `n_frames` frames sampled from the stub's first components."""
    ms = stub_model_set(rng, n_emit=3, dim=dim, full=full)
    x = sample_alternating(rng, ms, ("L", "R"), n_frames)
    for hmm in ms.hmms.values():
        for state in hmm.states:
            g0 = state.gaussian
            w = rng.dirichlet(np.full(n_mix, 2.0))
            comps = [Mixture(float(w[0]), g0)]
            for k in range(1, n_mix):
                a = rng.normal(size=(dim, dim))
                cov = a @ a.T + 0.5 * np.eye(dim) if full else None
                mean = g0.mean + rng.normal(scale=1.5, size=dim)
                g = Gaussian.from_covariance(mean, cov) if full else \
                    Gaussian.diagonal(mean, rng.uniform(0.3, 2.0, size=dim))
                comps.append(Mixture(float(w[k]), g))
            state.streams[0].mixtures = comps
    return ms, x


def marginal_model_set(ms, dims):
    """The same models with every component replaced by its marginal on `dims`."""
    hmms = {}
    for name, hmm in ms.hmms.items():
        states = [State([Stream([Mixture(m.weight, marginal(m.gaussian, dims))
                                 for m in s.streams[0].mixtures])]) for s in hmm.states]
        hmms[name] = HMM(name, states, hmm.trans_mat.copy())
    return ModelSet(Options(len(dims), cov_kind=ms.options.cov_kind), hmms)


def run(dec, x):
    out = [dec.push(v) for v in x]
    return [d for d in out if d is not None] + dec.flush()


def reference_log_b(net, x, dims):
    """log b_j(x) by hand: log-sum-exp of log w + each component's marginal."""
    out = np.empty((x.shape[0], len(net.pdfs)))
    for p, state in enumerate(net.pdfs):
        terms = [np.log(m.weight) + marginal(m.gaussian, dims).log_likelihood(x[:, dims])
                 for m in state.streams[0].mixtures]
        out[:, p] = np.logaddexp.reduce(terms, axis=0)
    return out


@pytest.mark.parametrize("full", [False, True])
def test_online_scores_of_a_masked_mixture_are_the_logsumexp_of_component_marginals(full):
    rng = np.random.default_rng(SEED)          # seed 1717
    ms, x = mixture_model_set(rng, 3, 5, full, 40)
    net = alternating(ms, ("L", "R"))
    dims = np.array([0, 2, 3])
    dec = OnlineDecoder(net, dims=dims)
    ref = reference_log_b(net, x, dims)
    # the per-frame scorer (push) and the batched one (push_many, replay)
    per_frame = np.stack([dec._scorer(v) for v in x[:, dims]])
    np.testing.assert_allclose(per_frame, ref, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(dec._scorer.many(x[:, dims]), ref, rtol=1e-10, atol=1e-9)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), T=st.integers(8, 50), full=st.booleans(),
       n_mix=st.integers(2, 4), loop=st.booleans())
def test_masked_online_viterbi_on_mixtures_gives_the_offline_viterbi_path(seed, T, full,
                                                                           n_mix, loop):
    """With a lag covering the take the online decoder's path is the offline
    Viterbi path of the same network on the marginal mixtures (the same
    dimensions), and its scores are the offline ones."""
    rng = np.random.default_rng(seed)
    ms, x = mixture_model_set(rng, n_mix, 4, full, T)
    dims = np.sort(rng.choice(4, size=2, replace=False))
    x = x + rng.normal(scale=0.5, size=(T, 4))
    net = free_loop(ms) if loop else alternating(ms, ("L", "R"))
    offline = decode(net, x[:, dims], scorer=StateScorer(net.pdfs, (4,), dims=dims))
    ms_marg = marginal_model_set(ms, dims)
    net_marg = free_loop(ms_marg) if loop else alternating(ms_marg, ("L", "R"))
    offline_marg = decode(net_marg, x[:, dims])
    np.testing.assert_array_equal(offline.states, offline_marg.states)
    got = run(OnlineDecoder(net, dims=dims, strategy="fixed-lag", lag=T), x)
    np.testing.assert_array_equal([d.index for d in got], offline.states)
    # forward-only decisions: the same as on the marginal models, frame by frame
    a = run(OnlineDecoder(net, dims=dims), x)
    b = run(OnlineDecoder(net_marg), x[:, dims])
    assert [d.index for d in a] == [d.index for d in b]
    np.testing.assert_allclose([d.log_likelihood for d in a], [d.log_likelihood for d in b],
                               rtol=1e-9, atol=1e-9)


def test_masked_online_decoder_on_htk_trained_full_mixtures(fixtures_dir):
    """HTK's HERest output (2 full-covariance components per state): the
    online decoder's masked scores are the hand reference."""
    ms = read_mmf(fixtures_dir / "hhed/full/mix2_herest_bin/hmmdefs")
    net = free_loop(ms)
    rng = np.random.default_rng(SEED)
    dims = np.sort(rng.choice(ms.options.vec_size, size=21, replace=False))
    comps = [m.gaussian for st_ in net.pdfs[:3] for m in st_.streams[0].mixtures]
    x = np.stack([g.mean for g in comps]) + 0.05 * rng.standard_normal(
        (len(comps), ms.options.vec_size))
    dec = OnlineDecoder(net, dims=dims)
    ref = reference_log_b(net, x, dims)
    per_frame = np.stack([dec._scorer(v) for v in x[:, dims]])
    np.testing.assert_allclose(per_frame, ref, rtol=1e-10, atol=1e-8)
