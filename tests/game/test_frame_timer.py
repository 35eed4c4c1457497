"""The per-scene frame timer keeps a bounded window of recent frames and counts every frame."""
from game.frame_timer import KEPT_FRAMES, FrameTimer


def test_the_window_is_bounded_and_the_count_is_whole():
    timer = FrameTimer()
    for k in range(KEPT_FRAMES + 500):
        timer.add_logic("island", 2.0 if k < 500 else 1.0)
        timer.add_render("island", 4.0)
    timer.add_logic("island", 90.0, one_off=True)
    summary = timer.summary()["island"]
    assert len(timer.logic_ms["island"]) == KEPT_FRAMES and len(timer.render_ms["island"]) == KEPT_FRAMES
    assert summary["frames"] == KEPT_FRAMES + 500                      # one-off frames are not counted
    assert summary["logic_ms_median"] == 1.0                           # the oldest frames left the window
    assert summary["scene_load_ms_max"] == 90.0
