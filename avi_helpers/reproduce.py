"""The headless runner: execute the numbered notebooks with papermill, from one process.

Usage::

    python -m avi_helpers.reproduce                    # every notebook, outputs in results/
    python -m avi_helpers.reproduce -n 01 02           # a subset, by number or name
    python -m avi_helpers.reproduce -p interactive False -o /tmp/run

Writes under the output folder: ``notebooks/`` (executed copies), ``html/`` (an HTML export
of each), ``figures/``, ``values/`` (written by the notebooks themselves),
``comparison.csv`` and ``summary.md``, ``verdicts.csv`` and ``verdicts.md`` (the ledger). Parameter names are checked against every selected
notebook's ``parameters`` cell before anything runs; a failing notebook is reported with
its cell and error, the others still run, and the exit status is non-zero.
"""

import argparse
import ast
import sys
import time
from pathlib import Path

from .paths import NOTEBOOKS_DIR, RESULTS_DIR, REPO_ROOT, output_dirs
from .values import write_comparison, write_ledger

__all__ = ["find_notebooks", "parse_value", "check_parameters", "run", "main"]


def find_notebooks(selection=None, notebooks_dir=NOTEBOOKS_DIR):
    """Numbered notebooks ``NN_name.ipynb`` in order, optionally filtered.

    ``selection`` items match a notebook by its number (``"3"``, ``"03"``), its stem
    (``"03_engine_model"``) or its name; an item that matches nothing is an error.
    """
    books = sorted(p for p in Path(notebooks_dir).glob("[0-9][0-9]_*.ipynb"))
    if not selection:
        return books
    chosen = []
    for item in selection:
        hits = [p for p in books if item in (p.name, p.stem, p.stem[:2])
                or (item.isdigit() and int(item) == int(p.stem[:2]))]
        if not hits:
            names = ", ".join(p.stem for p in books)
            raise ValueError(f"no notebook matches {item!r}; there are: {names}")
        chosen.extend(h for h in hits if h not in chosen)
    return sorted(chosen)


def parse_value(text):
    """Parse a ``-p`` value: a Python literal (number, bool, None, list, quoted string) or a plain string."""
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def check_parameters(notebooks, params):
    """Map each notebook to the parameters it declares; refuse names no selected notebook has."""
    import papermill as pm

    declared = {nb: set(pm.inspect_notebook(str(nb))) for nb in notebooks}
    for nb, names in declared.items():
        if "output_dir" not in names:
            raise ValueError(f"{nb.name} has no 'output_dir' parameter (every notebook needs one)")
    unknown = [k for k in params if not any(k in names for names in declared.values())]
    if unknown:
        raise ValueError(f"unknown parameter(s) {unknown}; the selected notebooks declare: "
                         f"{sorted(set().union(*declared.values()))}")
    return {nb: {k: v for k, v in params.items() if k in names} for nb, names in declared.items()}


def _export_html(nb_path, html_path):
    import nbformat
    from nbconvert import HTMLExporter

    body, _ = HTMLExporter().from_notebook_node(nbformat.read(str(nb_path), as_version=4))
    Path(html_path).write_text(body)


def run(selection=None, params=None, output_dir=None, notebooks_dir=NOTEBOOKS_DIR, html=True,
        progress=True, log=print):
    """Execute notebooks; return ``{stem: None or error text}``.

    Parameters
    ----------
    selection : list of str, optional
        Notebooks to run (see :func:`find_notebooks`); default all.
    params : dict, optional
        Parameters injected into every notebook that declares them.
    output_dir : str or Path, optional
        Output root (default ``results/``); passed to the notebooks as ``output_dir``.
    """
    import papermill as pm

    params = dict(params or {})
    if "output_dir" in params:
        raise ValueError("set the output folder with output_dir=..., not as a parameter")
    notebooks = find_notebooks(selection, notebooks_dir)
    if not notebooks:
        raise ValueError(f"no notebooks found in {notebooks_dir}")
    per_nb = check_parameters(notebooks, params)
    root, _, values_dir = output_dirs(output_dir if output_dir is not None else RESULTS_DIR)
    (root / "notebooks").mkdir(exist_ok=True)
    (root / "html").mkdir(exist_ok=True)
    status = {}
    for nb in notebooks:
        out = root / "notebooks" / nb.name
        p = dict(per_nb[nb], output_dir=str(root))
        log(f"== {nb.stem}  parameters: {p}")
        t0 = time.perf_counter()
        try:
            pm.execute_notebook(str(nb), str(out), parameters=p, kernel_name="python3",
                                cwd=str(Path(notebooks_dir)), progress_bar=progress)
            status[nb.stem] = None
            log(f"   ok in {time.perf_counter() - t0:.1f} s")
        except pm.PapermillExecutionError as err:
            status[nb.stem] = f"cell {err.exec_count}: {err.ename}: {err.evalue}"
            log(f"   FAILED in cell {err.exec_count}: {err.ename}: {err.evalue}")
        except Exception as err:  # kernel died, bad notebook file, ...
            status[nb.stem] = f"{type(err).__name__}: {err}"
            log(f"   FAILED: {type(err).__name__}: {err}")
        if html and out.exists():
            _export_html(out, root / "html" / f"{nb.stem}.html")
    rows = write_comparison(values_dir, root)
    log(f"== {len(rows)} values compared: {root / 'summary.md'}")
    verdicts = write_ledger(values_dir, root)
    log(f"== {len(verdicts)} verdicts on the paper: {root / 'verdicts.md'}")
    return status


def main(argv=None):
    """Command-line entry point; returns the exit status (0 all ran, 1 a notebook failed, 2 bad options)."""
    ap = argparse.ArgumentParser(prog="python -m avi_helpers.reproduce", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("-n", "--notebooks", nargs="*", help="notebooks to run (number or name)")
    ap.add_argument("-p", "--parameter", nargs=2, action="append", default=[],
                    metavar=("NAME", "VALUE"), help="set a notebook parameter (repeatable)")
    ap.add_argument("-o", "--output-dir", default=str(RESULTS_DIR.relative_to(REPO_ROOT)),
                    help="output folder (default: results/ in the repository)")
    ap.add_argument("--no-html", action="store_true", help="skip the HTML export")
    args = ap.parse_args(argv)
    params = {k: parse_value(v) for k, v in args.parameter}
    try:
        status = run(args.notebooks, params, args.output_dir, html=not args.no_html)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    failed = {k: v for k, v in status.items() if v}
    for k, v in failed.items():
        print(f"FAILED {k}: {v}", file=sys.stderr)
    print(f"{len(status) - len(failed)} of {len(status)} notebooks ran")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
