"""tools/chapter_determinism.py's masking rule: it hides wall-clock figures, tqdm bars and
matplotlib's random animation ids, and nothing else."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from chapter_determinism import normalise  # noqa: E402  (tools/ is a folder of scripts)


@pytest.mark.parametrize(("text", "expected", "count"), [
    ("trained in 4.2 s, loss 0.31", "trained in <time>, loss 0.31", 1),
    ("timing: collect 0.0 s, camp 21.4 s", "timing: collect <time>, camp <time>", 2),
    ("1,234 transitions/s and 7.8 it/s", "<time> and <time>", 2),
    ("took 2 min (3 seconds of it compiling)", "took <time> (<time> of it compiling)", 2),
    ('<img id="_anim_img727827c60f3b4895986c624f19336d44">', '<img id="_anim_img<id>">', 1),
    ('onclick="anim7e38b23c6fcc492eaf7914aa75073827.faster()"', 'onclick="anim<id>.faster()"', 1),
    ('id="_anim_radio2_7e38b23c6fcc492eaf7914aa75073827"', 'id="_anim_radio2_<id>"', 1),
    ('name="_anim_loop_selecteb4e114b47ab4064a4f332b89881c167"', 'name="_anim_loop_select<id>"', 1),
])
def test_masks_durations_rates_and_animation_ids(text, expected, count):
    assert normalise(text) == (expected, count)


@pytest.mark.parametrize("text", [
    "diag 0.313, max off-diagonal 0.395",  # numbers without a time unit are compared
    "5 seeds, 20000 steps, K = 6",
    "sha256 727827c60f3b4895986c624f19336d44727827c60f3b4895986c624f19336d44",  # a content hash
    "run 727827c60f3b4895986c624f19336d44",  # 32 hex digits that are not an animation id
    "12 samples, 3 hidden layers, 2 seeds",  # a letter right after "s" or "h": not a duration
])
def test_leaves_everything_else_alone(text):
    assert normalise(text) == (text, 0)


def test_drops_tqdm_bars_whole():
    text = "before\nvae on grid2d:   5%|▌         | 1000/20000 [17:20<5:29:30,  1.04s/it]\nafter"
    assert normalise(text) == ("before\nafter", 1)
