"""Checks of the built site that Sphinx's warnings do not catch (run by .ci/run after the
build): every local link and image resolves to a file of the site, no command-line option
is typeset with an en dash (``–quick`` for ``--quick``) and no code carries curly quotes
(either breaks a copied command), and the footer names its copyright holder.

Usage: ``python docs/check_site.py docs/_build/html`` — exit status 1 with one line per
problem.  (What needs a browser — tables and equations overflowing their column — is left
to the theme, furo, which scrolls them.)
"""

from __future__ import annotations

import re
import sys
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


if __name__ == "__main__":
    site = Path(sys.argv[1] if len(sys.argv) > 1 else "docs/_build/html")
    found = check(site)
    for line in found:
        print(line, file=sys.stderr)
    sys.exit(1 if found else 0)
