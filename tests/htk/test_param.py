"""htk.param: worked examples, the HTK reference files, and error messages."""
import struct
from pathlib import Path

import numpy as np
import pytest

from gaitkit.errors import HTKFormatError
from gaitkit.htk import param as P

TAKE = "dataset-1_walk_happy_002"


@pytest.fixture(scope="module")
def pdir(fixtures_dir) -> Path:
    return fixtures_dir / "param"


def _header_bytes(n, period, size, kind, order=">"):
    return struct.pack(order + "iihH", n, period, size, kind)


# ---------------------------------------------------------------- kinds

@pytest.mark.parametrize("name, code", [
    ("WAVEFORM", 0), ("LPC", 1), ("LPREFC", 2), ("LPCEPSTRA", 3), ("IREFC", 5),
    ("MFCC", 6), ("FBANK", 7), ("MELSPEC", 8), ("USER", 9), ("DISCRETE", 10),
    ("PLP", 11), ("ANON", 12),
    ("USER_D_A", 0x309), ("USER_C", 0x409), ("USER_K", 0x1009),
    ("MFCC_E_D_A", 6 | 0o100 | 0o400 | 0o1000), ("MFCC_0", 6 | 0o20000),
    ("MFCC_E_D_N_A_Z", 6 | 0o100 | 0o400 | 0o200 | 0o1000 | 0o4000),
    ("USER_D_A_T", 9 | 0o400 | 0o1000 | 0o100000), ("USER_V", 9 | 0o40000),
    ("USER_D_A_C_K", 0x309 | 0o2000 | 0o10000),
])
def test_kind_codes_are_htks_octal_bits(name, code):
    assert P.parse_kind(name) == code
    assert P.kind_name(code) == name


def test_qualifiers_in_any_order_are_spelled_in_htks_order():
    assert P.kind_name(P.parse_kind("USER_K_C_A_D")) == "USER_D_A_C_K"
    assert P.kind_name(P.parse_kind("MFCC_0_Z_E")) == "MFCC_E_Z_0"


def test_lpdelcep_is_lpcepstra_with_deltas():
    assert P.parse_kind("LPDELCEP") == P.LPCEPSTRA | P.HASDELTA


def test_third_differential_bit_survives_the_signed_header_field(tmp_path):
    path = tmp_path / "t.htk"
    data = np.arange(8 * 4, dtype=np.float32).reshape(8, 4)
    P.write_param(path, data, 100000, "USER_D_A_T")
    assert path.read_bytes()[10:12] == struct.pack(">H", 9 | 0o400 | 0o1000 | 0o100000)
    assert P.read_param(path).kind_name == "USER_D_A_T"


@pytest.mark.parametrize("text, message", [
    ("USR", "base kind 'USR'"), ("user", "base kind 'user'"),
    ("USER_X", "unknown parameter kind qualifier _X"), ("", "base kind ''"),
])
def test_bad_kind_names(text, message):
    with pytest.raises(ValueError, match=message):
        P.parse_kind(text)


def test_kind_name_rejects_unknown_base_codes():
    with pytest.raises(ValueError, match="base kind 13"):
        P.kind_name(13)


# ---------------------------------------------------------------- header, _K, _C

def test_header_is_twelve_big_endian_bytes_without_padding():
    h = P.ParamHeader(107, 333333, 84, 9)
    raw = P.pack_header(h)
    assert raw == bytes.fromhex("0000006b" "00051615" "0054" "0009")
    assert P.unpack_header(raw) == h
    assert P.pack_header(h, byte_order="little") == bytes.fromhex("6b000000" "15160500" "5400" "0900")


def test_crc_worked_example():
    # crc = ((1 * 65536 + 2) mod 36897) * 65536 + 3 mod 36897, by hand:
    # 65538 mod 36897 = 28641; 28641 * 65536 + 3 = 1877016579; mod 36897 = 1877016579 - 50872 * 36897
    words = np.array([1, 2, 3], dtype=np.uint16)
    expected = 0
    for w in (1, 2, 3):
        expected = (expected * 65536 + w) % 36897
    assert expected == 1877016579 % 36897
    assert P.crc_checksum(words) == expected


def test_crc_matches_the_sequential_definition_across_block_boundaries():
    rng = np.random.default_rng(seed=20261213)
    for n in (0, 1, 65535, 65536, 65537, 3 * 65536 + 17):
        words = rng.integers(0, 65536, size=n).astype(np.uint16)
        crc = 0
        for w in words.tolist():
            crc = (crc * 65536 + w) % 36897
        assert P.crc_checksum(words) == crc, n


def test_crc_in_parts_equals_crc_of_the_whole():
    rng = np.random.default_rng(seed=20261214)
    words = rng.integers(0, 65536, size=5 * 65536 + 123).astype(np.uint16)
    whole = P.crc_checksum(words)
    for cut in (0, 1, 70000, 65536 * 2, words.size - 5, words.size):
        assert P.crc_checksum(words[cut:], P.crc_checksum(words[:cut])) == whole, cut


def test_compression_worked_example():
    # One column from -1 to 3: A = 65534 / 4 = 16383.5, B = 2 * 32767 / 4 = 16383.5;
    # x = 1 -> 1 * 16383.5 - 16383.5 = 0; x = 3 -> 32767; x = -1 -> -32767.
    # A constant column gets A = 1 and B = its value.
    data = np.array([[-1.0, 5.0], [1.0, 5.0], [3.0, 5.0]], dtype=np.float32)
    A, B, shorts = P.compress_columns(data)
    np.testing.assert_array_equal(A, np.array([16383.5, 1.0], dtype=np.float32))
    np.testing.assert_array_equal(B, np.array([16383.5, 5.0], dtype=np.float32))
    np.testing.assert_array_equal(shorts, [[-32767, 0], [0, 0], [32767, 0]])
    np.testing.assert_array_equal(P.decompress_columns(A, B, shorts), data)


def test_compression_rounds_half_away_from_zero():
    # x*A - B = +-0.5 exactly: HTK adds 0.5 with the value's sign, then truncates
    data = np.array([[0.0], [2.0 / 65534], [4.0 / 65534]], dtype=np.float32)
    A, B, shorts = P.compress_columns(data)
    t = (data * A - B).astype(np.float32)
    expected = np.trunc(t.astype(np.float64) + np.where(t < 0, -0.5, 0.5))
    np.testing.assert_array_equal(shorts, expected.astype(np.int16))


# ---------------------------------------------------------------- HTK's files

def test_reads_the_user_file_as_hlist_prints_it(pdir):
    p = P.read_param(pdir / f"{TAKE}.USER.htk")
    assert p.header == P.ParamHeader(107, 333333, 84, P.USER)
    assert p.data.shape == (107, 21) and p.data.dtype == np.float32
    first = (pdir / "dumps" / f"{TAKE}.USER.raw.txt").read_text().splitlines()[0]
    assert "".join(f"{v:e} " for v in p.data[0].astype(np.float64)) == first


@pytest.mark.parametrize("variant, kind, crc", [
    ("USER_K", "USER_K", 35351), ("USER_C_K", "USER_C_K", 26266),
    ("USER_D_A_K", "USER_D_A_K", 5868), ("USER_D_A_C_K", "USER_D_A_C_K", 7164),
])
def test_crc_files_verify(pdir, variant, kind, crc):
    p = P.read_param(pdir / "variants" / f"{TAKE}.{variant}.htk")
    assert p.kind_name == kind
    assert p.crc == crc


@pytest.mark.parametrize("variant, twin", [("USER_K", None), ("USER_C", None),
                                           ("USER_D_A_K", None), ("USER_C_K", "USER_C")])
def test_compressed_and_crc_files_decode_to_their_twins(pdir, variant, twin):
    p = P.read_param(pdir / "variants" / f"{TAKE}.{variant}.htk")
    if twin is None and not p.header.compressed:
        twin_path = pdir / (f"{TAKE}.USER.htk" if variant == "USER_K" else f"{TAKE}.USER_D_A.htk")
        np.testing.assert_array_equal(p.data, P.read_param(twin_path).data)
    elif twin is not None:
        q = P.read_param(pdir / "variants" / f"{TAKE}.{twin}.htk")
        np.testing.assert_array_equal(p.data, q.data)
    else:
        src = P.read_param(pdir / f"{TAKE}.USER.htk").data
        np.testing.assert_allclose(p.data, src, rtol=0, atol=1.2e-5)


def test_compressed_values_equal_the_exact_dump(shared_htk):
    dumps = shared_htk / "param" / "dumps"
    for variant in ("USER_C", "USER_D_A_C"):
        p = P.read_param(shared_htk / "param" / "variants" / f"{TAKE}.{variant}.htk")
        lines = (dumps / f"{TAKE}.{variant}.exact.txt").read_text().split()
        exact = np.array([float(x) for x in lines], dtype=np.float32).reshape(p.data.shape)
        np.testing.assert_array_equal(p.data, exact)


@pytest.mark.parametrize("variant, kind", [
    ("USER_C", "USER"), ("USER_C_K", "USER_K"), ("USER_K", "USER_K"),
])
def test_writer_is_byte_identical_to_hcopy(pdir, tmp_path, variant, kind):
    src = P.read_param(pdir / f"{TAKE}.USER.htk")
    out = tmp_path / "out.htk"
    P.write_param(out, src.data, src.samp_period, kind, compress="_C" in variant)
    assert out.read_bytes() == (pdir / "variants" / f"{TAKE}.{variant}.htk").read_bytes()


def test_every_shared_parameter_file_reads_and_rewrites_identically(shared_htk, tmp_path):
    files = sorted((shared_htk / "param").glob("*/*.htk"))
    assert len(files) == 29 + 29 + 11
    out = tmp_path / "o.htk"
    for f in files:
        p = P.read_param(f)
        if p.header.compressed:     # re-compressing the decoded values is not the test
            assert P.read_header(f).n_samples == p.n_frames + 4 and p.compression is not None
            continue
        P.write_param(out, p.data, p.samp_period, p.parm_kind)
        assert out.read_bytes() == f.read_bytes(), f.name


# ---------------------------------------------------------------- byte orders, kinds

def test_little_endian_files(tmp_path):
    data = np.linspace(-1, 1, 30, dtype=np.float32).reshape(10, 3)
    path = tmp_path / "le.htk"
    P.write_param(path, data, 100000, "USER", crc=True, byte_order="little")
    raw = path.read_bytes()
    assert raw[:4] == struct.pack("<i", 10)
    p = P.read_param(path, byte_order="little")
    np.testing.assert_array_equal(p.data, data)
    with pytest.raises(HTKFormatError, match=r"sampPeriod is -1601830656 .*wrong byte order"):
        P.read_param(path)


def test_waveform_is_int16_samples(tmp_path):
    samples = np.array([0, 1, -1, 32767, -32768], dtype=np.int16)
    path = tmp_path / "w.htk"
    P.write_param(path, samples, 625, "WAVEFORM")
    assert path.stat().st_size == 12 + 10
    p = P.read_param(path)
    assert p.data.dtype == np.int16 and p.data.shape == (5, 1)
    np.testing.assert_array_equal(p.data[:, 0], samples)


def test_irefc_is_scaled_int16(tmp_path):
    path = tmp_path / "r.htk"
    P.write_param(path, np.array([[0.5, -0.25]]), 100000, "IREFC")
    p = P.read_param(path)
    np.testing.assert_allclose(p.data, [[16384 / 32767, -8192 / 32767]], rtol=0, atol=1e-7)


@pytest.mark.parametrize("args, message", [
    ((np.zeros((0, 3)), 100000, "USER"), "at least one frame"),
    ((np.zeros((4, 3)), 0, "USER"), "sample period 0 "),
    ((np.zeros((4, 3)), 100_000_001, "USER"), "sample period 100000001 "),
    ((np.zeros((4, 4)), 100000, "USER_D_A"), "4 columns cannot be split"),
    ((np.zeros((4, 2)), 100000, "USER_A"), "_A needs _D"),
    ((np.zeros((4, 1300)), 100000, "USER"), "5200-byte samples"),
    ((np.zeros((4, 2)), 100000, "WAVEFORM"), "one column"),
    ((np.array([[np.nan]]), 100000, "USER_C"), "NaN"),
    ((np.array([[0.0, 1.0], [np.inf, 0.0]]), 100000, "USER"),
     r"x.htk: cannot write NaN or infinite values \(frame 1, component 0 is inf\)"),
    ((np.array([[1e39]]), 100000, "USER"), r"infinite values \(frame 0, component 0 is 1e\+39"),
])
def test_writer_refuses_what_htk_could_not_read(tmp_path, args, message):
    with pytest.raises(ValueError, match=message):
        P.write_param(tmp_path / "x.htk", *args)
    assert not (tmp_path / "x.htk").exists()


# ---------------------------------------------------------------- errors name the place

def _write(tmp_path, raw, name="bad.htk"):
    path = tmp_path / name
    path.write_bytes(raw)
    return path


def test_truncated_header(tmp_path):
    with pytest.raises(HTKFormatError, match=r"\(byte 5\): truncated header: 5 of 12"):
        P.read_param(_write(tmp_path, b"\0" * 5))


def test_truncated_data_names_the_frame(tmp_path):
    raw = _write(tmp_path, _header_bytes(3, 100000, 8, 9) + b"\0" * 20).read_bytes()
    with pytest.raises(HTKFormatError, match=r"byte 32, frame 2\): truncated file: 32 bytes, "
                                             r"ends in frame 2; the header says 3 samples of 8 "
                                             r"bytes = 36 bytes") as info:
        P.read_param(_write(tmp_path, raw))
    assert info.value.offset == 32 and info.value.frame == 2


def test_missing_crc(tmp_path):
    path = _write(tmp_path, _header_bytes(1, 100000, 4, 9 | P.HASCRCC) + b"\0" * 5)
    with pytest.raises(HTKFormatError, match="the 2-byte CRC at byte 16 is missing"):
        P.read_param(path)


def test_extra_bytes(tmp_path):
    path = _write(tmp_path, _header_bytes(1, 100000, 4, 9) + b"\0" * 7)
    with pytest.raises(HTKFormatError, match=r"file has 19 bytes but the header .* accounts "
                                             r"for 16: 3 extra bytes from byte 16"):
        P.read_param(path)


def test_bad_crc(tmp_path):
    path = tmp_path / "k.htk"
    P.write_param(path, np.ones((2, 2)), 100000, "USER", crc=True)
    raw = bytearray(path.read_bytes())
    raw[-1] ^= 1
    path.write_bytes(bytes(raw))
    with pytest.raises(HTKFormatError, match=r"\(byte 28\): bad CRC: stored \d+, data give \d+"):
        P.read_param(path)
    assert P.read_param(path, verify_crc=False).data.shape == (2, 2)


@pytest.mark.parametrize("header, message", [
    ((0, 100000, 4, 9), r"\(byte 0\): nSamples is 0"),
    ((-3, 100000, 4, 9), r"nSamples is -3"),
    ((1, 0, 4, 9), r"\(byte 4\): sampPeriod is 0"),
    ((1, 100_000_001, 4, 9), r"sampPeriod is 100000001 x 100 ns; gaitkit accepts"),
    ((1, 100000, 0, 9), r"\(byte 8\): sampSize is 0"),
    ((1, 100000, 5002, 9), r"sampSize is 5002"),
    ((1, 100000, 4, 13), r"\(byte 10\): bad parmKind 13 \(0o15\): base kind 13"),
    ((1, 100000, 4, 63), r"base kind 63"),
    ((1, 100000, 4, 9 | P.HASACCS), r"_A needs _D"),
    ((1, 100000, 6, 9), r"sampSize 6 is not a multiple of 4 bytes, as USER needs"),
    ((1, 100000, 20, 9 | P.HASDELTA | P.HASACCS), r"gives 5 components, which USER_D_A cannot "
                                                 r"split into 3 equal blocks"),
    ((1, 100000, 4, 0), r"WAVEFORM samples are 2 bytes"),
    ((3, 100000, 4, 9 | P.HASCOMPX), r"a compressed file needs 4 rows"),
])
def test_bad_headers(tmp_path, header, message):
    path = _write(tmp_path, _header_bytes(*header) + b"\0" * 64)
    with pytest.raises(HTKFormatError, match=message):
        P.read_param(path)


def test_zero_compression_scale(tmp_path):
    raw = _header_bytes(5, 100000, 2, 9 | P.HASCOMPX) + struct.pack(">ff", 0.0, 1.0) + b"\0" * 2
    with pytest.raises(HTKFormatError, match=r"\(byte 12\): compression scale A\[0\] is 0.0"):
        P.read_param(_write(tmp_path, raw))
