"""Repository, data and output folders, located from this file (never from the working directory)."""

from pathlib import Path

__all__ = ["REPO_ROOT", "DATA_DIR", "NOTEBOOKS_DIR", "RESULTS_DIR", "output_dirs"]

REPO_ROOT = Path(__file__).resolve().parent.parent
DATA_DIR = REPO_ROOT / "data"
NOTEBOOKS_DIR = REPO_ROOT / "notebooks"
RESULTS_DIR = REPO_ROOT / "results"


def output_dirs(output_dir=None):
    """Return ``(root, figures, values)`` output folders, creating them.

    Parameters
    ----------
    output_dir : str or Path, optional
        Root of the outputs; relative paths are taken from the repository root so that a
        notebook run from any working directory writes to the same place. Default
        ``results/``.
    """
    root = Path(output_dir) if output_dir is not None else RESULTS_DIR
    if not root.is_absolute():
        root = REPO_ROOT / root
    figures = root / "figures"
    values = root / "values"
    for p in (root, figures, values):
        p.mkdir(parents=True, exist_ok=True)
    return root, figures, values
