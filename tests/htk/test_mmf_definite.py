"""An ``<INVCOVAR>`` that is not positive definite is a format error at reading."""
import numpy as np
import pytest

from gaitkit.errors import HTKFormatError
from gaitkit.hmm import GaussianBank
from gaitkit.htk.mmf import format_mmf, parse_mmf, read_mmf

HEAD = "~o <VecSize> 2 <USER> <FullC>\n"
MODEL = """~h "a"
<BeginHMM>
<NumStates> 3
<State> 2
<Mean> 2
 0 0
{covar}<TransP> 3
 0 1 0
 0 0.5 0.5
 0 0 0
<EndHMM>
"""
# symmetric, eigenvalues 3 and -1
INDEFINITE = "<InvCovar> 2\n 1 2\n 1\n"


def test_indefinite_inverse_covariance_names_file_and_line(tmp_path):
    path = tmp_path / "bad.mmf"
    path.write_text(HEAD + MODEL.format(covar=INDEFINITE))
    with pytest.raises(HTKFormatError, match=r"bad.mmf:8:1: model 'a', stream 1: <INVCOVAR> 2 is "
                                             r"not positive definite \(smallest eigenvalue -1\), "
                                             r"so it is no inverse covariance"):
        read_mmf([path])


def test_indefinite_shared_macro_is_refused_where_it_is_defined():
    text = HEAD + '~i "shared"\n' + INDEFINITE + MODEL.format(covar='~i "shared"\n')
    with pytest.raises(HTKFormatError, match=r"macros:3:1: macro ~i 'shared': <INVCOVAR> 2 is not "
                                             r"positive definite"):
        parse_mmf(text.encode(), "macros")


def test_binary_indefinite_inverse_covariance_names_the_byte():
    good = parse_mmf((HEAD + MODEL.format(covar="<InvCovar> 2\n 2 1\n 2\n")).encode(), "ok")
    raw = format_mmf(good, binary=True)
    # the upper triangle (2, 1, 2) as big-endian float32, made (1, 2, 1)
    triangle = np.array([2, 1, 2], ">f4").tobytes()
    assert raw.count(triangle) == 1
    broken = raw.replace(triangle, np.array([1, 2, 1], ">f4").tobytes())
    with pytest.raises(HTKFormatError, match=r"bad.mmf \(byte \d+\): model 'a', stream 1: <INVCOVAR> "
                                             r"2 is not positive"):
        parse_mmf(broken, "bad.mmf")


def test_positive_definite_inverse_covariances_still_score(tmp_path):
    ms = parse_mmf((HEAD + MODEL.format(covar="<InvCovar> 2\n 2 1\n 2\n")).encode(), "ok.mmf")
    bank = GaussianBank([ms["a"].states[0].gaussian])
    # log N(0; 0, P^-1) = -0.5 (2 log 2 pi - log det P), det P = 3
    np.testing.assert_allclose(bank.log_likelihoods(np.zeros((1, 2))),
                               [[-0.5 * (2 * np.log(2 * np.pi) - np.log(3.0))]], rtol=1e-12)
