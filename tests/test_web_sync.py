"""Audio/visual sync of the browser player, measured from what is seen and heard.

A talk whose jaw opens exactly on the frames of tone bursts in its speech plays in headless
Chromium; the page records its audio output and reads back the presented canvas at every
animation frame (mpeg4fa/web/sync.py). Every sound onset is paired with the mouth opening
seen nearest to it: the offsets stay within 40 ms from the start, after a pause/resume and
after a seek. A talk built 100 ms out of sync is measured as such (the measurement can fail).
"""

from __future__ import annotations

import numpy as np
import pytest

from mpeg4fa.web.browser import Browser
from mpeg4fa.web.server import ServerThread
from mpeg4fa.web.sync import RECORD_JS, WATCH_JS, SyncResult, sync_offsets, sync_talk

BURSTS = [0.4 * k for k in range(1, 11)]  # 0.4 … 4.0 s
SECONDS = 4.4
OPEN_FRAME = 10  # the burst at 0.4 s


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    root = tmp_path_factory.mktemp("sync")
    (root / "sync.vrt").write_bytes(sync_talk(BURSTS, SECONDS))
    (root / "late.vrt").write_bytes(sync_talk(BURSTS, SECONDS, shift_s=0.1,
                                              title="sound 100 ms early"))
    with ServerThread(root) as server, Browser(400, 400) as browser:
        browser.driver.get(server.url + "/")
        browser.run_async("while (!window.mpeg4fa) await new Promise(r => setTimeout(r, 50));"
                          "return true;")
        yield browser


PLAY = RECORD_JS + """
  p.canvas.width = 256; p.canvas.height = 256;
  await p.load(arguments[1], { autoplay: false });
  await p.speech.flush();
""" + WATCH_JS + """
  record();
  watch();
  const marks = {};
  p.resume();
  await until(() => p.currentTime >= 1.75);
  p.pause();
  marks.paused = p.ctx.currentTime;
  await new Promise((r) => setTimeout(r, 400));
  p.resume();
  marks.resumed = p.ctx.currentTime;
  await until(() => p.currentTime >= 2.96);
  p.seek(0.2);
  marks.sought = p.ctx.currentTime;
  await until(() => p.currentTime >= 1.4);
  p.pause();
  return { rec: recording(), seen: seen(), marks,
           errors: p.stats.errors.concat(p.speech.errors) };
"""


def play(page: Browser, talk: str) -> tuple[SyncResult, np.ndarray, dict]:
    """Play ``talk`` from 0, pause at 1.75 s for 0.4 s, resume to 2.96 s, seek to 0.2 s,
    play to 1.4 s; return the sync result, each event's phase (start, resume, seek) and the
    context times of the pause, the resume and the seek."""
    r = page.run_async(PLAY, OPEN_FRAME, f"/talks/{talk}")
    assert not r["errors"], r["errors"]
    seen = r["seen"]
    assert seen["closed"] == 0 and seen["open"] > 20  # the open mouth is a visible change
    result = sync_offsets(r["rec"], seen)
    marks = r["marks"]
    phase = np.select([result.heard < marks["paused"], result.heard < marks["sought"]],
                      ["start", "resume"], "seek")
    assert (result.heard < marks["resumed"]).sum() == (phase == "start").sum()  # none paused
    return result, phase, marks


def test_mouth_opens_when_the_burst_is_heard(page):
    """From the start, after a pause/resume and after a backward seek, every tone burst is
    seen as a mouth opening within 40 ms of when it is heard (both read from the page's
    output: recorded audio, presented canvas). Events during which the page got no
    animation frame for over 25 ms (the shared machine did not run the browser) are not
    the player's doing and are left out, but at least 4 of the 10 must be measured."""
    result, phase, r = play(page, "sync.vrt")
    # start: 0.4 … 1.6; resumed at 1.75: 2.0, 2.4, 2.8; sought to 0.2: 0.4, 0.8, 1.2
    assert phase.tolist() == ["start"] * 4 + ["resume"] * 3 + ["seek"] * 3, (result, r)
    kept = ~result.stalled
    assert kept.sum() >= 4, result
    assert not len(result.unheard), result  # no opening without its sound
    for name in ("start", "resume", "seek"):
        ms = result.offsets[kept & (phase == name)] * 1000
        assert (np.abs(ms) <= 40).all(), (name, ms)  # NaN (no picture seen) fails too


def test_a_talk_out_of_sync_is_measured_out_of_sync(page):
    """The same talk with its bursts 100 ms before the mouth openings: the measurement sees
    the picture ~100 ms late on every event, so the 40 ms bound above fails on it."""
    result, phase, _ = play(page, "late.vrt")
    assert len(phase) == 10
    ms = result.offsets[~result.stalled] * 1000
    assert len(ms) >= 4, result
    assert (ms > 40).all(), ms
    assert np.median(ms) == pytest.approx(100, abs=35), ms
