"""The figure contract's check finds what a reader trips over, and nothing on a clean figure."""

import matplotlib.pyplot as plt
import pytest

from twomass.analysis.figure_check import check_figure
from twomass.analysis.plots import caption, label_points


def _kinds(fig):
    try:
        return sorted({p.kind for p in check_figure(fig)})
    finally:
        plt.close(fig)


def _clean():
    fig, ax = plt.subplots(figsize=(5, 3), constrained_layout=True)
    ax.plot([0, 1, 2], [0, 1, 4], label="θ₁")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("angle (rad)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig, ax


def test_a_clean_figure_has_no_problem():
    fig, _ = _clean()
    assert _kinds(fig) == []


def test_an_axis_without_a_label_is_found():
    fig, ax = _clean()
    ax.set_ylabel("")
    assert _kinds(fig) == ["unlabelled"]


def test_two_texts_over_each_other_are_found():
    fig, ax = _clean()
    ax.text(1.0, 2.0, "ZVD (invalid)")
    ax.text(1.0, 2.0, "EI (invalid)")
    assert _kinds(fig) == ["overlap"]


def test_a_text_the_axes_clip_is_found():
    fig, ax = _clean()
    ax.annotate("a label past the right edge", (2.0, 2.0), xytext=(5, 0), textcoords="offset points")
    assert "clipped" in _kinds(fig)


def test_a_legend_over_the_data_is_found():
    fig, ax = _clean()
    ax.legend(loc="center")
    ax.plot([0.8, 1.0, 1.2], [1.5, 2.0, 2.5])
    assert _kinds(fig) == ["covers data"]


@pytest.mark.parametrize("text", ["theta1 (rad)", "within +-2 %", "omega1 <= 3", "error of theta_f", "theta3 of 3 disks"])
def test_ascii_notation_is_found(text):
    fig, ax = _clean()
    ax.set_title(text)
    assert _kinds(fig) == ["notation"]


def test_every_disk_of_a_chain_has_its_symbol():
    from twomass.core.symbols import label, plain, symbol

    assert [symbol(f"theta{i}") for i in (1, 3, 12)] == ["θ₁", "θ₃", "θ₁₂"]
    assert symbol("k2") == "k₂" and symbol("J4") == "J₄" and symbol("omega5") == "ω₅" and symbol("plant") == "plant"
    assert plain("theta4 within +-1 % of theta_f") == "θ₄ within ±1 % of θf"
    assert label("omega3", "rad/s") == "ω₃ (rad/s)"


def test_crowded_tick_labels_are_found():
    fig, ax = _clean()
    ax.set_xticks([0, 0.01, 0.02], ["first long label", "second long label", "third"])
    assert "overlap" in _kinds(fig)


def test_labels_placed_by_label_points_and_a_caption_add_no_problem():
    fig, ax = _clean()
    points = [(1.0, 1.0), (1.0, 1.0), (1.02, 1.05), (2.0, 4.0)]  # two at one place, one beside, one in a corner
    label_points(ax, points, ["ZVD", "EI", "robust k, order 2", "residual-bounded"])
    caption(fig, "plant table1: θf = 1 rad, Umax = 3.8 mN·m")
    assert _kinds(fig) == []
