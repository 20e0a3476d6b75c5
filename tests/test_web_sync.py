"""Audio/visual sync of the browser player, measured from what is seen and heard.

A talk whose jaw opens exactly on the frames of tone bursts in its speech plays in headless
Chromium; the page records its audio output and reads back every picture drawn, stamped with
the animation frame by which it is presented (mpeg4fa/web/sync.py). Every sound onset is
paired with the mouth opening seen nearest to it: the offsets stay within 40 ms from the
start, after a pause/resume and after a seek. A talk built 100 ms out of sync is measured as
such (the measurement can fail).
"""

from __future__ import annotations

import numpy as np
import pytest

from mpeg4fa.web.browser import Browser
from mpeg4fa.web.server import ServerThread
from mpeg4fa.web.sync import SYNC_BURSTS, SYNC_SECONDS, play_sync_talk, sync_talk


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    root = tmp_path_factory.mktemp("sync")
    (root / "sync.vrt").write_bytes(sync_talk(SYNC_BURSTS, SYNC_SECONDS))
    (root / "late.vrt").write_bytes(sync_talk(SYNC_BURSTS, SYNC_SECONDS, shift_s=0.1,
                                              title="sound 100 ms early"))
    with ServerThread(root) as server, Browser(400, 400) as browser:
        browser.driver.get(server.url + "/")
        browser.run_async("while (!window.mpeg4fa) await new Promise(r => setTimeout(r, 50));"
                          "return true;")
        yield browser


def measured_run(page, url: str):
    """A run of play_sync_talk in which at least 4 events were measured (not stalled): on a
    shared machine the browser may not be scheduled for long stretches, which makes a run
    no measurement at all; such a run is repeated, up to 3 runs."""
    for _ in range(3):
        result, phase, marks = play_sync_talk(page, url)
        if (~result.stalled).sum() >= 4:
            return result, phase, marks
    raise AssertionError(f"the browser stalled in every run: {result}")


def test_mouth_opens_when_the_burst_is_heard(page):
    """From the start, after a pause/resume and after a backward seek, every tone burst is
    seen as a mouth opening within 40 ms of when it is heard (both read from the page's
    output: recorded audio, presented canvas). Events during which the page got no
    animation frame for over 30 ms (the shared machine did not run the browser) are not
    the player's doing and are left out, but at least 4 of the 10 must be measured."""
    result, phase, r = measured_run(page, "/talks/sync.vrt")
    # start: 0.4 … 1.6; resumed at 1.75: 2.0, 2.4, 2.8; sought to 0.2: 0.4, 0.8, 1.2
    assert phase.tolist() == ["start"] * 4 + ["resume"] * 3 + ["seek"] * 3, (result, r)
    kept = ~result.stalled
    assert not len(result.unheard), result  # no opening without its sound
    for name in ("start", "resume", "seek"):
        ms = result.offsets[kept & (phase == name)] * 1000
        assert (np.abs(ms) <= 40).all(), (name, ms)  # NaN (no picture seen) fails too


def test_a_talk_out_of_sync_is_measured_out_of_sync(page):
    """The same talk with its bursts 100 ms before the mouth openings: the measurement sees
    the picture ~100 ms late on every event (a stall of the browser only delays it more), so
    the 40 ms bound above fails on it."""
    result, phase, _ = play_sync_talk(page, "/talks/late.vrt")
    assert len(phase) >= 10  # (a sound just before the pause or the seek is heard too)
    ms = result.offsets * 1000
    ms = ms[np.isfinite(ms)]  # a sound just before the pause or seek has no picture
    assert len(ms) >= 8, result
    assert (ms > 40).all(), ms
    assert np.median(ms) >= 65, ms
