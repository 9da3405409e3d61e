"""docs/check_site.py, the built site's check in CI, finds what it is there to find."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("check_site", ROOT / "docs" / "check_site.py")
check_site = importlib.util.module_from_spec(spec)
spec.loader.exec_module(check_site)


def test_broken_links_en_dashed_options_curly_code_quotes_and_an_empty_footer(tmp_path):
    (tmp_path / "ok.html").write_text('<p>run <code>forcealloc reproduce --quick</code></p>'
                                      '<a href="bad.html#x">b</a><img src="fig.png">'
                                      '<footer>© 2026, us</footer>')
    (tmp_path / "fig.png").write_bytes(b"")
    (tmp_path / "bad.html").write_text('<p>use –quick</p><a href="REPORT.md">r</a>'
                                       '<pre>study = “x”</pre><footer>©. |</footer>')
    problems = check_site.check(tmp_path)
    assert all(p.startswith("bad.html:") for p in problems), problems
    kinds = " ".join(problems)
    for words in ("'REPORT.md' has no file", "en dash", "curly quote", "no copyright holder"):
        assert words in kinds, problems


def test_the_browser_check_sees_what_overflows_is_cut_off_or_does_not_load(tmp_path):
    """Rendered in headless Chromium: a table wider than the page and not in a scrolling box,
    code cut off by a box that hides overflow and a missing image are reported; a wide table
    in a scrolling box is not."""
    import pytest

    chrome = check_site.browser()
    if chrome is None:
        pytest.skip("no chromium here (Debian: apt-get install chromium); .ci/run installs it")
    (tmp_path / "p.html").write_text(
        '<html><body><article style="width:600px"><table style="width:3000px"><tr><td>wide'
        '</td></tr></table><div style="overflow:hidden;width:500px"><pre style="width:2000px">'
        'cut</pre></div><div style="overflow-x:auto;width:500px"><table style="width:2000px">'
        '<tr><td>scrolls</td></tr></table></div><img src="missing.png"></article></body></html>')
    found = check_site.check_in_browser(tmp_path, chrome)
    assert sorted(found) == sorted(['p.html: runs past the page: table "wide"',
                                    'p.html: cut off: pre "cut"',
                                    "p.html: image not loaded: missing.png"]), found
