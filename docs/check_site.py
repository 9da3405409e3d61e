"""Checks of the built site that Sphinx's warnings do not catch (run by .ci/run after the
build): every local link and image resolves to a file of the site, no command-line option
is typeset with an en dash (``–quick`` for ``--quick``) and no code carries curly quotes
(either breaks a copied command), and the footer names its copyright holder.

With ``--browser`` each page is also rendered in headless Chromium (Debian's ``chromium``) at
1280 × 900, after MathJax has typeset it, and a script on the page reports every table,
equation, image or code block whose right edge runs past the page's article without a
scrolling box around it (or is cut off by a box that hides overflow), and every image that
did not load.

Usage: ``python docs/check_site.py [--browser] docs/_build/html`` — exit status 1 with one
line per problem.
"""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlparse


class _Page(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.refs: list[str] = []
        self.code_depth = 0
        self.code: list[str] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "a" and a.get("href"):
            self.refs.append(a["href"])
        if tag in ("img", "script") and a.get("src"):
            self.refs.append(a["src"])
        if tag in ("pre", "code", "kbd"):
            self.code_depth += 1

    def handle_endtag(self, tag):
        if tag in ("pre", "code", "kbd") and self.code_depth:
            self.code_depth -= 1

    def handle_data(self, data):
        (self.code if self.code_depth else self.text).append(data)


def check(site: Path) -> list[str]:
    problems: list[str] = []
    for page in sorted(site.rglob("*.html")):
        p = _Page()
        p.feed(page.read_text(encoding="utf-8", errors="replace"))
        rel = page.relative_to(site)
        for ref in p.refs:
            u = urlparse(ref)
            if u.scheme or u.netloc or not u.path:
                continue
            target = (page.parent / unquote(u.path)).resolve()
            if not target.exists():
                problems.append(f"{rel}: link or image {ref!r} has no file in the site")
        text, code = "".join(p.text), "".join(p.code)
        for m in re.finditer(r"(?<![\w-])–[a-z][a-z-]+", text + "\n" + code):
            problems.append(f"{rel}: option typeset with an en dash: {m.group(0)!r}")
        for m in re.finditer(r"[“”‘’]", code):
            problems.append(f"{rel}: curly quote in code: …{code[max(0, m.start() - 30):m.end() + 10]!r}")
        if "©." in text or "©  |" in text:
            problems.append(f"{rel}: the footer names no copyright holder")
    return problems


#: Runs in the page: after load (and MathJax's typesetting), the elements that overflow the
#: article visibly or are cut off, and the images that did not load, as JSON in #site-check.
_PROBE = """<script>
window.addEventListener('load', () => {
  const mj = window.MathJax && window.MathJax.startup && window.MathJax.startup.promise;
  Promise.resolve(mj).catch(() => null).then(() => setTimeout(() => {
    const bad = [];
    const main = document.querySelector('article') || document.body;
    const limit = main.getBoundingClientRect().right + 2;
    for (const el of main.querySelectorAll('table, mjx-container, img, pre, .math')) {
      const r = el.getBoundingClientRect();
      if (r.width === 0 || r.right <= limit) continue;
      let box = null;
      for (let p = el.parentElement; p && p !== main.parentElement; p = p.parentElement) {
        const o = getComputedStyle(p).overflowX;
        if (o !== 'visible') { box = o; break; }
      }
      const what = el.tagName.toLowerCase() + ' "' +
        (el.getAttribute('src') || el.textContent || '').trim().replace(/\\s+/g, ' ').slice(0, 50) + '"';
      if (box === null) bad.push('runs past the page: ' + what);
      else if (box === 'hidden' || box === 'clip') bad.push('cut off: ' + what);
    }
    for (const img of document.images)
      if (!img.complete || img.naturalWidth === 0) bad.push('image not loaded: ' + img.getAttribute('src'));
    const out = document.createElement('pre');
    out.id = 'site-check';
    out.textContent = JSON.stringify(bad);
    document.body.appendChild(out);
  }, 300));
});
</script>"""


def browser() -> str | None:
    """The headless browser's command (Debian's chromium), or None."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return name
    return None


def _render(chrome: str, page: Path) -> list[str]:
    text = page.read_text(encoding="utf-8", errors="replace")
    with tempfile.NamedTemporaryFile("w", suffix=".html", dir=page.parent, delete=False,
                                     encoding="utf-8") as tmp:
        tmp.write(text.replace("</body>", _PROBE + "</body>", 1))
    try:
        out = subprocess.run([chrome, "--headless", "--no-sandbox", "--disable-gpu",
                              "--hide-scrollbars", "--window-size=1280,900",
                              "--virtual-time-budget=15000", "--dump-dom",
                              Path(tmp.name).as_uri()],
                             capture_output=True, text=True, timeout=120)
    finally:
        Path(tmp.name).unlink()
    m = re.search(r'<pre id="site-check">(.*?)</pre>', out.stdout, re.S)
    if not m:
        return ["the page did not finish rendering in the browser"]
    return json.loads(html.unescape(m.group(1)))


def check_in_browser(site: Path, chrome: str, jobs: int = 2) -> list[str]:
    """Every page of ``site`` rendered by ``chrome`` (see the module docstring)."""
    pages = sorted(p for p in site.rglob("*.html") if "_sources" not in p.parts)
    with ThreadPoolExecutor(jobs) as pool:
        found = list(pool.map(lambda p: _render(chrome, p), pages))
    return [f"{p.relative_to(site)}: {line}" for p, lines in zip(pages, found) for line in lines]


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--browser"]
    site = Path(args[0] if args else "docs/_build/html")
    found = check(site)
    if "--browser" in sys.argv[1:]:
        chrome = browser()
        if chrome is None:
            found.append("--browser: no chromium found (Debian: apt-get install chromium)")
        else:
            found += check_in_browser(site, chrome)
    for line in found:
        print(line, file=sys.stderr)
    print(f"{site}: {len(found)} problem(s)")
    sys.exit(1 if found else 0)
