"""Execute the notebook series with nbclient; write executed copies and HTML.

    python scripts/run_notebooks.py [--quick] [--out reports] [--data DIR] [--only 02 03]

Parameters are injected papermill-style: a cell after the one tagged
``parameters`` overrides them. A failed check (an ``assert``) or any error fails
the run with the notebook and cell named. Committed notebooks stay without outputs.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = ROOT / "notebooks"


def inject(nb, overrides: dict):
    src = "# injected parameters\n" + "\n".join(f"{k} = {v!r}" for k, v in overrides.items())
    cell = nbformat.v4.new_code_cell(src)
    cell.metadata["tags"] = ["injected-parameters"]
    idx = next((i for i, c in enumerate(nb.cells) if "parameters" in c.metadata.get("tags", [])), -1)
    nb.cells.insert(idx + 1, cell)
    return nb


def execute(path: Path, overrides: dict, out_dir: Path | None = None, timeout: int = 1200) -> Path | None:
    nb = inject(nbformat.read(path, as_version=4), overrides)
    client = NotebookClient(
        nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
    )
    try:
        client.execute()
    finally:
        if out_dir is not None:
            out_dir.mkdir(parents=True, exist_ok=True)
            nbformat.write(nb, out_dir / path.name)
    if out_dir is None:
        return None
    from nbconvert import HTMLExporter

    html, _ = HTMLExporter().from_notebook_node(nb)
    target = out_dir / (path.stem + ".html")
    target.write_text(html)
    return target


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="QUICK = True (small, for CI)")
    ap.add_argument("--out", default=str(ROOT / "reports"), help="executed notebooks and HTML go here")
    ap.add_argument("--data", default=None, help="DATA directory for run sets (default ../data)")
    ap.add_argument("--only", nargs="*", help="notebook number prefixes to run, e.g. 02 03")
    args = ap.parse_args(argv)
    out = Path(args.out).resolve()
    overrides = {"QUICK": args.quick, "FIGURES": str(out / "figures")}
    if args.quick:
        overrides["TIME_FACTOR"] = 2.5  # quick mode: the virtual rig's clock runs faster (more overruns)
    if args.data:
        overrides["DATA"] = str(Path(args.data).resolve())
    paths = sorted(NOTEBOOKS.glob("[0-9][0-9]_*.ipynb"))
    if args.only:
        paths = [p for p in paths if p.name[:2] in args.only]
    for p in paths:
        t0 = time.perf_counter()
        try:
            html = execute(p, overrides, out)
        except CellExecutionError as exc:
            print(f"FAILED {p.name}: {str(exc)[-2000:]}", file=sys.stderr)
            return 1
        print(f"{p.name}: {time.perf_counter() - t0:.1f} s -> {html}")
    print(f"report: {out} (HTML per notebook, figures in {out / 'figures'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
