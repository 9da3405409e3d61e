"""Sphinx configuration of the forcealloc documentation (``pip install -e ".[docs]"``, then
``sphinx-build -W -b html docs docs/_build/html``).

Every page that describes code is generated from the code at build time (``_generate``): a
page per method from its module's docstring, the registry and metric tables from
``fa.methods()`` and ``fa.metrics.METRICS``, the CLI reference from its argparse parser, the
API reference by autodoc; the notebooks are executed into the site; the reproduction report
and the benchmark tables are the committed ones in ``benchmarks/results``.

Why Sphinx rather than MkDocs: the code's docstrings are numpy-style reStructuredText with
literal math blocks, which autodoc + napoleon read as they are (mkdocstrings wants Markdown or
Google style); sphinx-argparse renders the CLI from its parser; MyST-NB executes the
notebooks; and it is what the ecosystem's own references (CVXPY, Pinocchio, CasADi, NumPy)
are built with, so their intersphinx-style layout is familiar to our readers.
"""

from __future__ import annotations

import importlib
import inspect
import re
import shutil
import sys
from pathlib import Path

HERE = Path(__file__).parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

project = "forcealloc"
author = "the forcealloc developers"
copyright = "2026, the forcealloc developers"
extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon", "sphinx.ext.mathjax", "myst_nb",
              "sphinxarg.ext"]
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
html_theme = "furo"                 # wide tables and equations scroll instead of being cut off
smartquotes = False                 # "--quick" and "quotes" stay what a user copies
html_static_path = ["_static"]
html_css_files = ["forcealloc.css"]     # wide notebook tables and equations scroll
html_title = "forcealloc"
autodoc_typehints = "none"
autodoc_member_order = "bysource"
napoleon_numpy_docstring = True
napoleon_google_docstring = False
napoleon_use_ivar = True           # "Attributes" as fields: properties are documented once
myst_enable_extensions = ["dollarmath"]
myst_heading_anchors = 3
nb_execution_mode = "auto"          # the notebooks are committed without outputs: run them
nb_execution_timeout = 600
nb_execution_raise_on_error = True
nb_execution_show_tb = True
suppress_warnings = ["myst.header"]  # the included benchmark reports start at their own level


def rst_safe(doc: str) -> str:
    """A plain-text docstring as reStructuredText: every indented block after a blank line is
    a literal block (its paragraph ends in ``::``), and ``|`` outside them is literal (not a
    substitution)."""
    lines = inspect.cleandoc(doc).splitlines()
    out: list[str] = []
    in_block = False
    for i, line in enumerate(lines):
        blank = not line.strip()
        indented = line.startswith(" ") and not blank
        prev_blank = i == 0 or not lines[i - 1].strip()
        if indented and prev_blank and not in_block:
            # a new indented block: make its paragraph introduce a literal block
            j = len(out) - 1
            while j >= 0 and not out[j].strip():
                j -= 1
            para = out[j] if j >= 0 else ""
            bullet = re.match(r"\s*([*-]|\d+\.)\s", para or "")
            if j >= 0 and not para.rstrip().endswith("::") and not bullet:
                out[j] = para.rstrip()[:-1] + "::" if para.rstrip().endswith(":") else para + " ::"
            in_block = True
        elif not indented and not blank:
            in_block = False
        if not in_block and not blank:
            if re.fullmatch(r"([=\-~^])\1{2,}", line.strip()) and out and out[-1].strip():
                line = line.strip()[0] * max(len(line.strip()), len(out[-1].rstrip()))
            else:
                line = line.replace("|", r"\|")
        out.append(line)
    return "\n".join(out) + "\n"


def _table(rows, header) -> str:
    """A list-table directive."""
    lines = [".. list-table::", "   :header-rows: 1", ""]
    for row in [header] + rows:
        lines.append("   * - " + str(row[0]).replace("|", r"\|"))
        lines += ["     - " + (str(c).replace("|", r"\|") or " ") for c in row[1:]]
    return "\n".join(lines) + "\n"


MODULE_PAGES = {  # module → page title (pages of the robots, gaits and harness)
    "forcealloc.robots.chen": "Chen's quadruped",
    "forcealloc.robots.jung_baek": "Jung & Baek's hexapod",
    "forcealloc.robots.urdf": "Robots from URDF",
    "forcealloc.gaits": "Gaits",
    "forcealloc.centroidal": "The centre-of-mass plan",
    "forcealloc.cycle": "Whole cycles",
    "forcealloc.sweep": "Sweeps on Dask",
    "forcealloc.codegen": "Generated C code",
}


def _generate() -> None:
    import forcealloc as fa

    gen = HERE / "_generated"
    if gen.exists():
        shutil.rmtree(gen)
    (gen / "methods").mkdir(parents=True)
    (gen / "modules").mkdir()
    df = fa.methods()
    names = list(df.name)
    for name in names:
        mod = importlib.import_module(f"forcealloc.formulations.{name}")
        spec = fa.get_method(name)
        facts = _table([["kind", spec.kind], ["backend", spec.backend],
                        ["solvers", ", ".join(spec.solvers) or "closed form"],
                        ["default solver", spec.default_solver or "—"],
                        ["fast path", spec.batch_solver if spec.batch else "no"],
                        ["derivatives (fa.sensitivity)", _DERIVATIVES.get(spec.differentiable, "none")],
                        ["friction model", spec.friction], ["equilibrium", spec.equilibrium],
                        ["options", "; ".join(f"{k}: {v}" for k, v in spec.options.items()) or "—"],
                        ["reference", spec.reference]], ["", name])
        title = f"``{name}``"
        (gen / "methods" / f"{name}.rst").write_text(
            f"{title}\n{'=' * len(title)}\n\n{facts}\n{rst_safe(mod.__doc__)}")
    rows = [[f":doc:`{r.name} </_generated/methods/{r.name}>`", r.kind, r.backend, r.friction, r.equilibrium,
             r.fast_path or "—", r.summary] for r in df.itertuples()]
    (gen / "registry.inc").write_text(_table(rows, ["name", "kind", "backend", "friction",
                                                    "equilibrium", "fast path", "what it solves"]))
    mt = [[m.name, m.unit, m.definition, m.scope] for m in fa.metrics.METRICS]
    (gen / "metrics_table.inc").write_text(_table(mt, ["metric", "unit", "definition", "scope"]))
    for mod, title in MODULE_PAGES.items():
        doc = importlib.import_module(mod).__doc__ or ""
        (gen / "modules" / f"{mod}.rst").write_text(
            f"{title}\n{'=' * len(title)}\n\n{rst_safe(doc)}")
    nb = gen / "notebooks"
    nb.mkdir()
    for f in sorted((ROOT / "notebooks").glob("*.ipynb")):
        shutil.copy(f, nb / f.name)
    rep = ROOT / "benchmarks" / "results" / "reproduce"
    (gen / "reproduce").mkdir()
    for f in sorted(rep.glob("*.png")):
        shutil.copy(f, gen / "reproduce" / f.name)
    # the tables REPORT.md's reasons name ("jung_baek_sensitivity.md: ..."): on the site as
    # pages of their own (orphans: reached from the report), the names as links to them
    report = (rep / "REPORT.md").read_text()
    for table in sorted({m for m in re.findall(r"\b([\w-]+\.md)\b", report) if (rep / m).exists()}):
        (gen / "reproduce" / table).write_text("---\norphan: true\n---\n\n# " + table[:-3] + "\n\n"
                                               + (rep / table).read_text())
        report = re.sub(rf"(?<![\[(/])\b{re.escape(table)}\b", f"[{table}]({table})", report)
    (gen / "reproduce" / "REPORT.md").write_text(report)
    for f in ("SOLVE_TIME.md", "PEERS.md", "CASADI.md", "GRADIENTS.md"):
        shutil.copy(ROOT / "benchmarks" / "results" / f, gen / f)
    shutil.copy(ROOT / "CHANGELOG.md", gen / "CHANGELOG.md")
    _api_pages(gen)


#: What ``MethodSpec.differentiable`` means on a method's page.
_DERIVATIVES = {"quadratic": "forces and value (the shared quadratic statement's KKT system)",
                "margin": "the margin's gradient; the forces' at a unique vertex",
                "formula": "forces and value (the closed form in CasADi symbols)",
                "program": "forces and value (the method's own problem in CasADi symbols)"}


#: The public sub-namespaces of ``forcealloc`` documented name by name (their ``__all__``).
API_MODULES = ("forcealloc.robots", "forcealloc.gaits", "forcealloc.examples",
               "forcealloc.metrics", "forcealloc.batch", "forcealloc.plot", "forcealloc.jax",
               "forcealloc.sensitivity", "forcealloc.friction_models", "forcealloc.registry",
               "forcealloc.declarative", "forcealloc.conic.dispatch", "forcealloc.statement")


def _api_pages(gen: Path) -> None:
    """``api_modules.inc``: every name of each public sub-namespace's ``__all__``, by autodoc
    (names the top-level namespace re-exports are documented there and skipped here)."""
    import forcealloc as fa

    top = set(fa.__all__)
    lines = []
    for mod_name in API_MODULES:
        mod = importlib.import_module(mod_name)
        lines += [f"``{mod_name}``", "-" * (len(mod_name) + 4), ""]
        for name in mod.__all__:
            obj = getattr(mod, name)
            if name in top and getattr(fa, name, None) is obj:
                lines.append(f"* ``{mod_name}.{name}``: see :py:obj:`forcealloc.{name}`")
                continue
            if not (inspect.isclass(obj) or callable(obj)):      # a constant: no docstring
                lines.append(f"* ``{mod_name}.{name}`` — a ``{type(obj).__name__}`` constant "
                             "(see the module's source)")
                continue
            kind = "autoclass" if inspect.isclass(obj) else "autofunction"
            opts = ["   :members:"] if kind == "autoclass" else []
            lines += ["", f".. {kind}:: {mod_name}.{name}", *opts, ""]
        lines.append("")
    (gen / "api_modules.inc").write_text("\n".join(lines) + "\n")


_generate()
