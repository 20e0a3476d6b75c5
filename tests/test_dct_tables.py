"""The published DCT tables: reproducible from the training data, and the format page
shows exactly them."""

from __future__ import annotations

from mpeg4fa._tools import dct_train


def test_training_reproduces_the_published_tables(shared_data):
    assert dct_train.main([str(shared_data / "fap"), "--check"]) == 0


def test_format_page_lists_the_published_tables(project_root):
    page = (project_root / "docs" / "formats" / "fap-dct.md").read_text()
    begin = page.index("<!-- BEGIN tables")
    body = page[page.index("-->", begin) + 3:page.index("<!-- END tables -->")]
    assert body.strip() == dct_train.tables_markdown().strip()


def test_synthetic_speech_is_deterministic_and_plausible():
    a = dct_train.speech_like(300, 30.0, seed=1)
    b = dct_train.speech_like(300, 30.0, seed=1)
    assert a.equals(b)
    assert a.validate() is a
    assert set(a.faps_used()) >= {1, 2, 3, 19, 20, 21, 22, 48, 49, 50}
    assert len(set(a.viseme[:, 0].tolist())) > 5  # visemes change
    assert (a.values[:, 18] > 900).any()  # at least one blink
