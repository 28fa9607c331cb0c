"""HTK command lines and the tool mirrors' typed options (gaitkit.htk.args)."""
from __future__ import annotations

import pytest
from hypothesis import given, settings, strategies as st

from gaitkit.decode.hvite import HViteOptions
from gaitkit.errors import UsageError
from gaitkit.htk.args import beam_triple, beam_values
from gaitkit.htk.hhed import HHEdOptions
from gaitkit.train.herest import HERestOptions
from gaitkit.train.hinit import HInitOptions

names = st.text("abcxyz/._", min_size=1, max_size=8).filter(lambda s: not s.startswith("-"))
values = st.floats(min_value=0.0, max_value=1e4, allow_nan=False)
beams = st.one_of(st.none(), values.map(lambda f: (f, 0.0, f)),
                  st.tuples(values, st.floats(0.5, 100.0), values.map(lambda v: v + 1e4)))
flags = st.sets(st.sampled_from("tmvw"), min_size=1).map(frozenset)


@settings(max_examples=60, deadline=None)
@given(trace=st.integers(0, 7), configs=st.lists(names, max_size=2).map(tuple),
       models=st.lists(names, min_size=1, max_size=3).map(tuple), beam=beams,
       update=flags, min_var=st.one_of(st.none(), st.floats(0.0, 10.0)),
       parallel=st.one_of(st.none(), st.integers(0, 500)), data=st.lists(names, max_size=3))
def test_herest_options_round_trip_through_the_command_line(trace, configs, models, beam,
                                                            update, min_var, parallel, data):
    opts = HERestOptions(trace=trace, configs=configs, macro_files=models, beam=beam,
                         update_flags=update, min_variance=min_var, parallel=parallel,
                         hmm_list="models.list", data_files=tuple(data))
    assert HERestOptions.from_argv(opts.to_argv()) == opts


@settings(max_examples=40, deadline=None)
@given(uniform=st.booleans(), max_iter=st.integers(0, 50), label=st.one_of(st.none(), names),
       eps=st.floats(0.0, 1.0))
def test_hinit_options_round_trip(uniform, max_iter, label, eps):
    opts = HInitOptions(uniform=uniform, max_iter=max_iter, segment_label=label, epsilon=eps,
                        model="proto", data_files=("a.htk",))
    assert HInitOptions.from_argv(opts.to_argv()) == opts


def test_to_argv_is_htk_s_command_line():
    opts = HViteOptions(echo_command=True, show_config=True, trace=1, macro_files=("m",),
                        word_network="wdnet", out_mlf="o.mlf", states=True,
                        beam=(250.0, 0.0, 250.0), dict_file="dict", hmm_list="list",
                        data_files=("a.htk", "b.htk"))
    assert opts.to_argv() == ["-A", "-D", "-T", "1", "-H", "m", "-w", "wdnet", "-i", "o.mlf",
                              "-f", "-t", "250.0", "dict", "list", "a.htk", "b.htk"]
    assert opts.echo_line() == "HVite " + " ".join(opts.to_argv()) + " "
    given = ["-T", "1", "-f", "-w", "wdnet", "-H", "m", "dict", "list"]
    assert HViteOptions.from_argv(given).echo_line() == "HVite " + " ".join(given) + " "


def test_beam_forms():
    assert beam_triple(250.0, "HERest") == (250.0, 0.0, 250.0)
    assert beam_triple((1.0, 2.0, 3.0), "HVite") == (1.0, 2.0, 3.0)
    assert beam_values((250.0, 0.0, 250.0)) == ["250.0"]
    assert beam_values((1.0, 2.0, 3.0)) == ["1.0", "2.0", "3.0"]
    with pytest.raises(UsageError, match=r"HVite: -t takes 1 or 3 values \(f \[i l\]\)"):
        beam_triple((1.0, 2.0), "HVite")


@pytest.mark.parametrize("argv, message", [
    (["-H", "m", "a"], r"HHEd: expected 2 file argument\(s\), got 1"),
    (["-w", "x", "-w", "y", "a", "b"], "HHEd: -w given more than once"),
    (["-Z", "a", "b"], "HHEd: unknown or unsupported switch -Z"),
])
def test_from_argv_errors_name_the_tool_and_switch(argv, message):
    with pytest.raises(UsageError, match=message):
        HHEdOptions.from_argv(argv)


def test_options_are_frozen():
    opts = HHEdOptions(edit_script="e.hed", hmm_list="list")
    with pytest.raises(AttributeError):
        opts.binary = True


def test_hcopy_refuses_label_options_given_directly_too():
    from gaitkit.htk import hcopy
    with pytest.raises(UsageError, match=r"HCopy: -L \(label dir\) is not supported"):
        hcopy.run(hcopy.HCopyOptions(label_dir="labels", words=("a.htk", "b.htk")))
