"""The notice board: one notice at a time in its band, fading in game time, parts for a long one, cleared by a
scene change (except the game's start-up notices, which the first scene shows)."""
import doctest

import pytest
from panda3d.core import NodePath

import game.notices
from game.hud import NOTICE_BAND, NOTICE_TEXT
from game.notices import FADE_S, MAX_WAITING, NoticeBoard, notice_seconds, split_to_width
from scenes.base import Scene
from tests.scenes.screen_layout import scene_services, screen_boxes

ASPECT = 16 / 9
DT_S = 1 / 30


@pytest.fixture
def board():
    return NoticeBoard(NodePath("aspect2d"), ASPECT)


def run(board, seconds):
    for _ in range(round(seconds / DT_S)):
        board.update(DT_S)


def test_the_module_examples_hold():
    assert doctest.testmod(game.notices).failed == 0


def test_a_notice_is_shown_in_its_band_with_the_units_drawn(board):
    board.post("New baseline: cervical rotation 59 deg")
    assert board.showing == "New baseline: cervical rotation 59°"
    texts = [b for b in screen_boxes(board.root.getParent()) if b.kind == "text"]
    assert len(texts) == 1
    assert NOTICE_BAND[0] <= texts[0].bottom and texts[0].top <= NOTICE_BAND[1]


def test_it_fades_out_in_game_time_and_the_next_follows(board):
    board.post("Input hydra lost: no device; retrying")
    board.post("Input hydra is back")
    stay_s = notice_seconds("Input hydra lost: no device; retrying")
    run(board, stay_s - FADE_S / 2)
    assert board.showing.startswith("Input hydra lost")
    assert board.shown.label.getColorScale()[3] == pytest.approx(0.5, abs=0.1)    # half way through the fade
    run(board, FADE_S / 2 + DT_S)
    assert board.showing == "Input hydra is back"
    run(board, notice_seconds("Input hydra is back") + DT_S)
    assert board.showing is None and board.root.getNumChildren() == 0
    assert list(board.all) == ["Input hydra lost: no device; retrying", "Input hydra is back"]


def test_no_notice_stays_longer_than_a_few_seconds(board):
    board.post("x " * 300)
    parts = len(board.waiting) + 1
    run(board, parts * 5.5 + 1)
    assert board.showing is None


def test_a_long_notice_is_shown_in_parts_that_each_fit_at_full_size(board):
    text = ("Skipped mini-game /home/clinic/games/broken: ModuleNotFoundError: No module named "
            "'not_a_module_anywhere'; check the folder given with --minigames-dir and reinstall the game")
    parts = split_to_width(text, board.width)
    assert len(parts) >= 2 and all(p.endswith(" …") for p in parts[:-1])
    assert " ".join(p.removesuffix(" …") for p in parts) == text
    board.post(text)
    for _ in parts:
        box = [b for b in screen_boxes(board.root.getParent()) if b.kind == "text"][0]
        assert box.right - box.left <= board.width and box.top - box.bottom < 2 * NOTICE_TEXT  # one line
        run(board, notice_seconds(board.showing) + DT_S)
    assert board.showing is None


def test_a_flood_keeps_only_the_newest_waiting(board):
    for i in range(20):
        board.post(f"notice {i}")
    assert board.showing == "notice 0" and list(board.waiting) == [f"notice {i}" for i in range(14, 20)]
    assert len(board.waiting) == MAX_WAITING and len(board.all) == 20


def test_a_scene_change_clears_the_board_but_the_first_scene_shows_the_start_up_notices(board):
    board.post("Skipped mini-game broken: ModuleNotFoundError")      # while the game starts
    board.scene_changed()                                             # the ship
    assert board.showing == "Skipped mini-game broken: ModuleNotFoundError"
    board.post("New baseline: neck rotation 151 deg")
    board.post("New baseline: neck flexion 97 deg")
    board.scene_changed()                                             # the results
    assert board.showing is None and not board.waiting and board.root.getNumChildren() == 0
    assert len(board.all) == 3


def test_every_scene_entered_clears_what_the_last_one_posted():
    class Plain(Scene):
        name = "plain"

    services = scene_services(ASPECT)
    first = Plain(services)
    first.enter()
    services.notices.post("Saved the settings of Lantern Lift")
    first.exit()
    second = Plain(services)
    second.enter()
    assert services.notices.showing is None
    second.exit()


def test_a_session_keeps_only_its_last_notices():
    """Every notice goes to the session log when posted; the board keeps the last ones for the summary, so a
    session left running for days does not hold them all (the hour-long soak saw the list grow)."""
    from game.notices import KEPT_NOTICES
    board = NoticeBoard(NodePath("aspect2d"), aspect=16 / 9)
    for number in range(KEPT_NOTICES + 50):
        board.post(f"notice {number}")
    assert len(board.all) == KEPT_NOTICES and board.all[-1] == f"notice {KEPT_NOTICES + 49}"
