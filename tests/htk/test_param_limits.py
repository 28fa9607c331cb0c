"""Parameter files at the edges: frame rates below HTK's, values that are not finite."""
import numpy as np
import pytest

from gaitkit.errors import GaitkitWarning, HTKFormatError
from gaitkit.htk import param as P


def _data(frames=6, dims=3):
    # seed 5: any finite values will do
    return np.random.default_rng(5).normal(size=(frames, dims)).astype(np.float32)


def test_five_frames_a_second_is_written_with_a_warning_and_read_back(tmp_path):
    path = tmp_path / "slow.htk"
    data = _data()
    with pytest.warns(GaitkitWarning, match=r"above 1000000 x 100 ns \(below 10 frames/s\): "
                                            r"gaitkit reads .* HTK 3.4.1's tools refuse"):
        P.write_param(path, data, 2_000_000, "USER")
    back = P.read_param(path)
    assert back.samp_period == 2_000_000
    np.testing.assert_array_equal(back.data, data)


def test_the_gaitkit_limit_on_the_sample_period(tmp_path):
    path = tmp_path / "x.htk"
    with pytest.warns(GaitkitWarning, match="below 10 frames/s"):
        P.write_param(path, _data(), P.GAITKIT_MAX_SAMP_PERIOD, "USER")
    assert P.read_header(path).samp_period == 100_000_000
    # a byte-swapped 30 fps header is far beyond the limit
    swapped = int.from_bytes((333333).to_bytes(4, "big"), "little")
    assert swapped > P.GAITKIT_MAX_SAMP_PERIOD


def _with_value(tmp_path, frame, comp, value, kind="USER", name="bad.htk"):
    """A valid file whose (frame, comp) value is then replaced on disk."""
    path = tmp_path / name
    data = _data()
    header = P.write_param(path, data, 333333, kind)
    raw = bytearray(path.read_bytes())
    offset = P.HEADER_SIZE + header.samp_size * frame + 4 * comp
    raw[offset:offset + 4] = np.array([value], ">f4").tobytes()
    path.write_bytes(bytes(raw))
    return path, offset


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_a_value_that_is_not_finite_is_refused_with_file_byte_and_frame(tmp_path, value):
    path, offset = _with_value(tmp_path, 4, 2, value)
    with pytest.raises(HTKFormatError, match=rf"bad.htk \(byte {offset}, frame 4\): component 2 "
                                             rf"is {value}; parameter files must hold finite "
                                             rf"numbers \(1 frame\(s\) do not\)"):
        P.read_param(path)
    with pytest.raises(HTKFormatError, match=r"frame 4\): component 2"):
        P.parse_param(path.read_bytes(), path="bad.htk")


def test_a_compressed_column_whose_offset_is_infinite_is_refused(tmp_path):
    path = tmp_path / "c.htk"
    header = P.write_param(path, _data(), 333333, "USER_C")
    raw = bytearray(path.read_bytes())
    dim = header.samp_size // 2
    b_1 = P.HEADER_SIZE + 4 * dim + 4           # B of column 1
    raw[b_1:b_1 + 4] = np.array([np.inf], ">f4").tobytes()
    path.write_bytes(bytes(raw))
    # every frame of column 1 decodes to inf; the first is named
    with pytest.raises(HTKFormatError, match=rf"\(byte {P.HEADER_SIZE + 2 * dim * 4 + 2}, "
                                             r"frame 0\): component 1 is inf; .*\(6 frame"):
        P.read_param(path)


def test_integer_kinds_are_not_checked_for_finiteness(tmp_path):
    path = tmp_path / "w.htk"
    P.write_param(path, np.array([[1], [-2], [3]], dtype=np.int16), 625, "WAVEFORM")
    assert P.read_param(path).data[:, 0].tolist() == [1, -2, 3]
