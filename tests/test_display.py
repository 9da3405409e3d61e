"""Short reprs and notebook HTML of the objects a notebook cell ends in (a 200-sample cycle's
repr used to be 33 000 characters)."""

from __future__ import annotations

import numpy as np

import forcealloc as fa


def test_reprs_are_a_line_and_say_what_matters():
    c = fa.examples.chen_crawl("II")
    cs = fa.solve_cycle(c, "socp_cone")
    sol = cs.solutions[0]
    for obj in (c, cs, c.stances[0], sol):
        assert len(repr(obj)) < 300 and "\n" not in repr(obj), type(obj).__name__
    assert "200 samples" in repr(c) and "3–4 feet down" in repr(c)
    assert "optimal 200" in repr(cs) and "socp_cone" in repr(cs)
    assert sol.status in repr(sol) and "required_mu" in repr(sol)


def test_html_summaries_escape_and_count():
    c = fa.examples.chen_crawl("II", samples=20)
    s = c.stances[0].with_mu(0.01)
    cs = fa.solve_cycle([s, c.stances[1]], "socp_cone")
    html = cs._repr_html_()
    n_inf = int(np.sum(cs.status == "infeasible"))
    assert f"infeasible {n_inf}" in html and "<table>" in html
    sol = fa.solve(s, "socp_cone")
    assert "infeasible" in sol._repr_html_() and "Stance" in s._repr_html_()
    from forcealloc._display import html_table

    assert "&lt;b&gt;" in html_table("t", [("k", "<b>")])          # values are escaped
    assert "chen_crawl_II" in c._repr_html_()
