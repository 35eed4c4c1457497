"""The study's measures on synthetic signals whose true answers the test knows: walking speed over uneven frames,
reaches with noise and a plateau, head swings one-sided, asymmetric and through the full arc, weeks and the +15 %."""
import math

import numpy as np
import pytest

from mocap.parameters.study import (
    CLINICAL_PROGRESS,
    NEUTRAL_SHARE,
    SwingTracker,
    first_clinical_progress,
    mean_over_time,
    reach_peaks,
    swing_arcs,
    swings,
    through_neutral,
    weekly_means,
)

RNG = np.random.default_rng(23)


def uneven_times(seconds, mean_dt=1 / 60):
    """Frame times as a game produces them: mostly 60 Hz, some slow frames."""
    dt = RNG.choice([mean_dt, 2 * mean_dt, 0.5 * mean_dt], size=int(seconds / mean_dt) + 10, p=[0.8, 0.1, 0.1])
    t = np.concatenate([[0.0], np.cumsum(dt)])
    return t[t <= seconds]


# --- mean over time ------------------------------------------------------------------------------------------
def test_the_mean_is_weighted_by_time_not_by_frame():
    t = np.concatenate([np.arange(0, 60, 0.5), np.arange(60, 240, 1 / 60)])   # slow frames first, then fast ones
    speed = np.where(t < 60, 2.0, 4.0)
    assert mean_over_time(t, speed) == pytest.approx((2 * 60 + 4 * 180) / 240, abs=0.01)
    assert np.mean(speed) > 3.9                     # the mean per frame is what it must not be


def test_a_ramp_has_its_exact_mean_on_uneven_frames():
    t = uneven_times(30)
    assert mean_over_time(t, 1.0 + 0.1 * t) == pytest.approx(1.0 + 0.05 * t[-1], rel=1e-9)


def test_gaps_are_skipped_and_nothing_is_none():
    t = [0, 1, 2, 3, 4, 5]
    assert mean_over_time(t, [4, 4, None, float("nan"), 2, 2]) == pytest.approx(3.0)
    assert mean_over_time(t, [None] * 6) is None
    assert mean_over_time([], []) is None
    assert mean_over_time([0, 1], [5.0, None]) == 5.0


def test_bad_input_says_what_is_wrong():
    with pytest.raises(ValueError, match="times for"):
        mean_over_time([0, 1], [1.0])
    with pytest.raises(ValueError, match="backwards"):
        mean_over_time([0, 2, 1], [1.0, 1.0, 1.0])


# --- reaches -------------------------------------------------------------------------------------------------
REST_M, START_M = 0.80, 1.05


def reach_signal(peaks_m, hold_s=0.0, up_s=1.2, rest_s=1.5, rate_hz=60.0, noise_m=0.0):
    """Rest, then per peak: a raised-cosine lift to the peak, an optional hold, the way down, rest."""
    parts, peak_times, t0 = [np.full(int(rest_s * rate_hz), REST_M)], [], rest_s
    for peak in peaks_m:
        up = REST_M + (peak - REST_M) * (1 - np.cos(np.linspace(0, np.pi, int(up_s * rate_hz)))) / 2
        hold = np.full(int(hold_s * rate_hz), peak)
        peak_times.append(t0 + (len(up) - 1) / rate_hz + hold_s / 2)
        parts += [up, hold, up[::-1], np.full(int(rest_s * rate_hz), REST_M)]
        t0 += (2 * len(up) + len(hold) + int(rest_s * rate_hz)) / rate_hz
    z = np.concatenate(parts)
    z = z + RNG.normal(0, noise_m, len(z)) if noise_m else z
    return np.arange(len(z)) / rate_hz, z, peak_times


def test_each_reach_is_found_at_its_true_top():
    truth = [1.70, 1.95, 1.82, 2.05, 1.60]
    t, z, times = reach_signal(truth)
    peaks = reach_peaks(t, z, START_M)
    assert [round(p.height_m, 3) for p in peaks] == pytest.approx(truth, abs=0.002)
    assert [p.t_s for p in peaks] == pytest.approx(times, abs=1 / 60)
    assert all(p.start_s < p.t_s < p.end_s for p in peaks)
    assert np.mean([p.height_m for p in peaks]) == pytest.approx(np.mean(truth), abs=0.002)


def test_noise_moves_the_tops_little_and_makes_no_reaches_at_rest():
    truth = [1.75, 1.90, 2.00]
    t, z, _ = reach_signal(truth, noise_m=0.004)
    peaks = reach_peaks(t, z, START_M)
    assert len(peaks) == 3
    assert [p.height_m for p in peaks] == pytest.approx(truth, abs=0.015)
    quiet = REST_M + RNG.normal(0, 0.01, 600)
    assert reach_peaks(np.arange(600) / 60, quiet, START_M) == []


def test_a_reach_held_at_the_top_counts_once_at_the_plateau():
    t, z, times = reach_signal([2.0], hold_s=1.5, noise_m=0.002)
    peaks = reach_peaks(t, z, START_M)
    assert len(peaks) == 1
    assert peaks[0].height_m == pytest.approx(2.0, abs=0.01)
    assert times[0] - 0.75 - 1 / 60 <= peaks[0].t_s <= times[0] + 0.75 + 1 / 60      # somewhere on the plateau


def test_a_flat_top_is_its_middle_and_a_sampled_top_is_refined():
    t = np.arange(9.0)
    flat = reach_peaks(t, [0.8, 1.2, 1.6, 2.0, 2.0, 2.0, 1.6, 1.2, 0.8], START_M)
    assert [(p.t_s, p.height_m) for p in flat] == [(4.0, 2.0)]
    sampled_s = np.r_[-0.1, np.arange(0.03, 1.0, 0.1), 1.1]         # 10 Hz, the true top (2.0 at 0.5) between
    coarse = 0.8 + 1.2 * np.sin(np.pi * sampled_s).clip(0)
    [peak] = reach_peaks(sampled_s, coarse, START_M)
    assert abs(peak.height_m - 2.0) < 0.1 * abs(coarse.max() - 2.0) and peak.t_s == pytest.approx(0.5, abs=0.01)


def test_cut_off_reaches_and_hidden_samples():
    t, z, _ = reach_signal([1.9, 2.0])
    z_cut = z[: len(z) - int(2.5 * 60)]                # the recording ends during the second reach
    assert len(reach_peaks(t[: len(z_cut)], z_cut, START_M)) == 1
    hidden = z.astype(object)
    hidden[200:210] = None                              # the wrist unseen for a moment
    assert len(reach_peaks(t, hidden, START_M)) == 2


# --- head swings ---------------------------------------------------------------------------------------------
def min_jerk(a, b, seconds, rate_hz=60.0):
    tau = np.linspace(0, 1, int(seconds * rate_hz))
    return a + (b - a) * (10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5)


def path(*legs, rate_hz=60.0):
    """Concatenate minimum-jerk legs (from, to, seconds) and pauses (angle, seconds as a 2-tuple)."""
    parts = [min_jerk(*leg, rate_hz=rate_hz) if len(leg) == 3 else np.full(int(leg[1] * rate_hz), leg[0])
             for leg in legs]
    angles = np.concatenate(parts)
    return np.arange(len(angles)) / rate_hz, angles


def test_noise_around_neutral_makes_no_arc():
    t = np.arange(0, 20, 1 / 60)
    assert swing_arcs(t, RNG.normal(0, 1.5, len(t)), min_arc_deg=20) == []


def test_a_one_sided_turn_passes_no_pipe_however_far():
    t, half = path((0, 0.5), (0, 50, 1.0), (50, 0.5), (50, 0, 1.0), (0, 0.5))
    assert swing_arcs(t, half, min_arc_deg=95) == []          # the bug of the issue: 50 deg to one side
    t, far = path((0, 0.5), (0, 100, 1.5), (100, 0, 1.5), (0, 0.5))
    assert swing_arcs(t, far, min_arc_deg=95) == []           # 100 deg, but never past neutral
    assert [round(s.arc_deg) for s in swings(t, far, 95)] == [100, 100]     # it was measured, not counted


def test_a_full_left_to_right_swing_is_one_arc_with_both_extremes():
    t, no = path((0, 0.5), (0, 50, 1.0), (50, -50, 2.0), (-50, 0, 1.0), (0, 0.5))
    [arc] = swing_arcs(t, no, min_arc_deg=95)
    assert (arc.from_deg, arc.to_deg, arc.arc_deg) == pytest.approx((50, -50, 100), abs=0.01)
    assert arc.start_s == pytest.approx(1.5, abs=0.02) and arc.end_s == pytest.approx(3.5, abs=0.02)
    assert arc.peak_dps == pytest.approx(1.875 * 100 / 2.0, rel=0.02)     # minimum jerk: 1.875 x mean speed
    assert math.isfinite(arc.smoothness)
    assert swing_arcs(t, no, min_arc_deg=105) == []           # short of a larger arc


def test_tracker_noise_does_not_inflate_the_peak_velocity():
    t, no = path((0, 0.5), (0, 70, 1.2), (70, -70, 2.4), (-70, 0, 1.2), (0, 0.5))
    [arc] = swing_arcs(t, no + RNG.normal(0, 0.5, len(no)), min_arc_deg=95)     # the tracker's half a degree
    assert arc.peak_dps == pytest.approx(1.875 * 140 / 2.4, rel=0.05)           # a frame difference: +50 %
    [clean] = swing_arcs(t, no, min_arc_deg=95)
    assert clean.sparc == pytest.approx(arc.sparc, abs=0.05) and clean.sparc < 0


def test_asymmetric_swings_count_when_each_side_is_a_quarter_of_the_arc():
    t, lopsided = path((0, 0.3), (0, 40, 1.0), (40, -70, 2.0), (-70, 40, 2.0), (40, 0, 1.0), (0, 0.3))
    arcs = swing_arcs(t, lopsided, min_arc_deg=95)
    assert [round(a.arc_deg) for a in arcs] == [110, 110]
    assert [(round(a.from_deg), round(a.to_deg)) for a in arcs] == [(40, -70), (-70, 40)]
    t, barely = path((0, 0.3), (0, -10, 0.5), (-10, 90, 2.0), (90, 0, 1.0), (0, 0.3))
    assert swing_arcs(t, barely, min_arc_deg=95) == []         # 10 deg is not the other side
    assert through_neutral(-NEUTRAL_SHARE * 95, 95 * (1 - NEUTRAL_SHARE), 95)


def test_noisy_repeated_swings_give_the_true_mean_arc():
    extremes = [0, 65, -75, 70, -80, 0]                  # arcs of 140, 145, 150 between the sides
    t, angles = path((0, 0.5), *[(a, b, 1.5) for a, b in zip(extremes, extremes[1:], strict=False)], (0, 0.5))
    noisy = angles + RNG.normal(0, 0.5, len(angles))     # about the tracker's head-angle noise
    arcs = swing_arcs(t, noisy, min_arc_deg=95)
    assert [a.arc_deg for a in arcs] == pytest.approx([140, 145, 150], abs=3.0)
    assert np.mean([a.arc_deg for a in arcs]) == pytest.approx(145, abs=2.0)


def test_smoother_swings_score_closer_to_zero():
    t, smooth = path((0, 0.3), (40, -40, 2.0), (-40, 0.3))
    shaky = smooth + 2.0 * np.sin(2 * np.pi * 6 * t)
    [a], [b] = swing_arcs(t, smooth, 60), swing_arcs(t, shaky, 60)
    assert a.smoothness > b.smoothness


def test_the_tracker_qualifies_on_the_frame_the_arc_is_reached_and_skips_gaps():
    tracker = SwingTracker(min_arc_deg=95)
    t, no = path((0, 0.3), (0, 50, 1.0), (50, -50, 2.0), (-50, 0.3))
    qualified = []
    for time_s, angle in zip(t, no, strict=True):
        q, _ = tracker.update(time_s, None if 1.5 < time_s < 1.6 else angle)
        qualified += [angle] if q else []
    assert len(qualified) == 1 and -50 < qualified[0] <= 50 - 95 + 0.8     # the first angle 95 deg from +50
    assert tracker.update(0.0, 10.0) == (False, None)                      # an old sample is ignored
    with pytest.raises(ValueError):
        SwingTracker(0)


# --- weeks and progress --------------------------------------------------------------------------------------
def test_weekly_means_sd_and_counts():
    points = [("W1", 3.0), ("W1", 4.0), ("W1", 5.0), ("W2", 4.5), ("W3", None), ("W2", 5.5)]
    assert weekly_means(points) == [("W1", 4.0, 1.0, 3), ("W2", 5.0, pytest.approx(math.sqrt(0.5)), 2)]


def test_the_first_clinically_relevant_session():
    assert CLINICAL_PROGRESS == 0.15
    assert first_clinical_progress([(1, 3.0), (2, 3.3), (3, 3.46), (4, 3.45)]) == 3
    assert first_clinical_progress([(1, 3.0), (2, 3.4)]) is None
    assert first_clinical_progress([(2, 0.0), (3, 5.0)]) is None and first_clinical_progress([]) is None
