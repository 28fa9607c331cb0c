"""Regression windows are range-checked at the config line that sets them."""
import numpy as np
import pytest

from gaitkit.errors import HTKFormatError
from gaitkit.htk.config import param_config, parse_config, Config
from gaitkit.htk.deltas import MAX_REGRESSION_WINDOW, regression_deltas


def _config(text):
    return Config(parse_config(text, "train.cfg"), "HCOPY")


@pytest.mark.parametrize("line, column, value", [
    ("DELTAWINDOW = 100000000", 15, "100000000"),
    ("HPARM: ACCWINDOW = 0", 20, "0"),
    ("THIRDWINDOW = -3", 15, "-3"),
])
def test_a_window_outside_its_range_names_the_config_line(line, column, value):
    name = line.split("=")[0].split(":")[-1].strip()
    cfg = _config("TARGETKIND = USER_D_A\n" + line + "\n")
    with pytest.raises(HTKFormatError, match=rf"train.cfg:2:{column}: {name} = {value} is "
                                             rf"outside 1..{MAX_REGRESSION_WINDOW}"):
        param_config(cfg)


def test_the_widest_window_is_accepted():
    pc = param_config(_config(f"DELTAWINDOW = {MAX_REGRESSION_WINDOW}\n"))
    assert pc.delta_window == 1000


def test_regression_deltas_refuse_a_window_beyond_the_limit():
    x = np.arange(12, dtype=np.float32).reshape(4, 3)
    with pytest.raises(ValueError, match=r"regression window must be an integer in 1..1000, "
                                         r"got 1001"):
        regression_deltas(x, MAX_REGRESSION_WINDOW + 1)
    # a window wider than the take is legal: the edge frames are replicated
    np.testing.assert_allclose(regression_deltas(x, 10)[0], regression_deltas(x, 10)[-1],
                               rtol=0, atol=0)
