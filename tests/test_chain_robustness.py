"""A chain's residual map (twomass.analysis.chain_robustness): the last disk's residual over two
springs' errors, by the exact stick–slip simulation."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from twomass.analysis.chain_robustness import residual_map, scaled_springs
from twomass.design.chain import ChainProblem, min_time_chain
from twomass.plant.chain import Chain, read_chain

THREE = Path(__file__).resolve().parent.parent / "docs" / "examples" / "three_disk.toml"


def test_each_springs_residual_grows_as_the_designs_order_says():
    """In the exact simulation, friction and all: off one spring by e alone, the nominal design's
    residual grows as e, robust to every spring as e², and to second order as e³ (doubling e from
    1 % multiplies it by 2, 4 and 8, on either side and for either spring)."""
    chain, design, _ = read_chain(THREE)
    T = 10e-3
    profiles = {}
    for name, change in (("nominal", {}), ("robust", {"robust": ("k",)}),
                         ("order 2", {"robust": ("k",), "robust_order": 2})):
        profiles[name] = (min_time_chain(ChainProblem(chain, 1.0, design["umax"], **change), T).u, T)
    m = residual_map(chain, profiles, 1.0, errors=(-0.02, -0.01, 0.0, 0.01, 0.02))
    assert m.springs == (1, 2) and m.settle == pytest.approx(3 * 2 * math.pi / chain.modes()[0][0])
    for name, growth in (("nominal", 2.0), ("robust", 4.0), ("order 2", 8.0)):
        r = m.residual[name]
        assert r[2, 2] < 1e-9  # the design chain: at rest
        for axis in (r[:, 2], r[2, :]):  # spring 1 alone, spring 2 alone
            both_sides = math.sqrt(axis[4] / axis[3] * axis[0] / axis[1])
            assert both_sides == pytest.approx(growth, rel=0.05), (name, both_sides)
    frame = m.to_frame()
    assert len(frame) == 3 * 25 and list(frame.columns) == ["profile", "k1_error", "k2_error", "residual_rad"]
    assert frame["residual_rad"].max() == pytest.approx(max(m.worst(n) for n in profiles))


def test_scaled_springs_moves_one_spring_or_every_one():
    chain = Chain(J=(1e-3, 2e-3, 3e-3), k=(2.0, 3.0), fc=0.01, fs=0.02)
    assert scaled_springs(chain, 0.1).k == pytest.approx((2.2, 3.3))
    assert scaled_springs(chain, -0.1, 2).k == pytest.approx((2.0, 2.7))
    assert scaled_springs(chain, 0.1, 1).fc == chain.fc and scaled_springs(chain, 0.1, 1).J == chain.J


@pytest.mark.parametrize(
    ("chain", "springs", "errors", "said"),
    [
        (Chain(J=(1e-3, 2e-3), k=(2.0,), fc=0.01, fs=0.02), (1, 2), (0.0,), "has one"),
        (Chain(J=(1e-3, 2e-3, 3e-3), k=(2.0, 3.0), fc=0.01, fs=0.02), (1, 1), (0.0,), "two different springs"),
        (Chain(J=(1e-3, 2e-3, 3e-3), k=(2.0, 3.0), fc=0.01, fs=0.02), (1, 3), (0.0,), "of 1 … 2"),
        (Chain(J=(1e-3, 2e-3, 3e-3), k=(2.0, 3.0), fc=0.01, fs=0.02), (1, 2), (np.nan,), "finite relative"),
    ],
)
def test_a_map_that_cannot_be_drawn_is_refused_naming_why(chain, springs, errors, said):
    with pytest.raises(ValueError, match=said):
        residual_map(chain, {"p": (np.full(10, 0.05), 5e-3)}, 0.1, springs=springs, errors=errors)
