"""envs.stand's fall criterion: what counts as not standing after holding the default pose."""

import math

from envs.stand import FELL_TILT, fallen


def test_upright_on_four_feet_or_kneeling_on_a_calf_is_standing():
    assert not fallen(0.28, 0.30, 0.0, 0.02)
    assert not fallen(0.25, 0.29, 0.0, 0.1, ["RL_calf", "RR_calf"])  # kneeling still holds the trunk up


def test_trunk_or_thigh_on_the_ground_is_fallen_even_under_the_tilt_limit():
    pitch = math.radians(56.9)  # (1.4, 0.6, 1.4, 1.4) on its front thighs, just under FELL_TILT
    assert pitch < FELL_TILT
    assert fallen(0.16, 0.30, 0.0, pitch, ["FL_thigh", "FR_thigh"])
    assert fallen(0.20, 0.30, 0.0, 0.0, ["trunk"])


def test_tilt_height_and_nan_are_fallen():
    assert fallen(0.28, 0.30, FELL_TILT + 0.01, 0.0)
    assert fallen(0.10, 0.30, 0.0, 0.0)
    assert fallen(float("nan"), 0.30, 0.0, 0.0)
