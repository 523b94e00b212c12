"""Notebook 03's first steps: its parameters checked (bad values refused by name, a band beyond
the plotted range clipped with a note), the model loaded (the engine, refitted to Table 1 when
asked, or a model file) and whether the run is the paper's configuration, in which the paper's
claims are asserted."""

from avi_helpers.report.section import Section
from avi_helpers.sampled import check_band
from avi_helpers.subjects.engine import load_parameters
from avi_helpers.subjects.engine.updating import calibrate
from avi_helpers.subjects.subject import load_subject

__all__ = ["checked_parameters", "load_run", "paper_configuration", "PAPER_CONFIGURATION"]

#: The paper's configuration of notebook 03 (Sec. 2, 3.4): the engine with 24 flexible modes,
#: reduced models of order 8 from 10 candidate modes, "<<" read as a factor 10, Fig. 4's band.
PAPER_CONFIGURATION = dict(
    n_flex=24, n_reduced=8, n_candidates=10, much_smaller=10.0, band=(20.0, 1000.0)
)


def checked_parameters(
    much_smaller, band, f_min, f_max, c_over_k_max, n_c_over_k, n_flex, model_path
):
    """Refuse parameters no analysis can use, naming them; clip a band that reaches beyond
    the plotted range ``f_min``-``f_max`` to it, with a note. Data: ``band``."""
    if much_smaller <= 1:
        raise ValueError(f"much_smaller must exceed 1, got {much_smaller}")
    band = check_band(band, "band")
    if not (c_over_k_max > 1e-4 and int(n_c_over_k) >= 2):
        raise ValueError(
            f"need c_over_k_max > 1e-4 s and n_c_over_k >= 2, got {c_over_k_max}, {n_c_over_k}"
        )
    if not (band[0] < f_max and band[1] > f_min):
        raise ValueError(f"band {band} must overlap f_min..f_max = {f_min:g}..{f_max:g} Hz")
    if model_path is None and (
        isinstance(n_flex, bool) or not isinstance(n_flex, int) or n_flex < 1
    ):
        raise ValueError(
            f"n_flex must be an integer of at least 1, got {n_flex!r}: n_flex = 0 is the "
            "rigid-subframe model, which this notebook compares the flexible one with"
        )
    sec = Section()
    if not f_min <= band[0] < band[1] <= f_max:
        sec.text(
            f"note: band {band} Hz reaches beyond the plotted range {f_min:g}-{f_max:g} Hz: "
            "clipped to it"
        )
        band = (max(band[0], f_min), min(band[1], f_max))
    sec.data["band"] = band
    return sec


def load_run(model_path, n_modes, n_flex, refit):
    """The model of the run: the engine of ``data/engine_parameters.json`` with ``n_flex``
    flexible subframe modes (with ``refit``, refitted to Table 1 first, as ``make calibrate``
    does), or the model file ``model_path``. Data: ``subj`` (the
    :class:`~avi_helpers.subjects.subject.Subject`), ``params`` (the engine's parameters)."""
    params = load_parameters()
    sec = Section()
    if refit and model_path is None:
        res = calibrate(params)  # the whole fit, as make calibrate runs it
        params = res.params
        sec.text(
            f"refitted (nominal and alternative starts): cost {res.cost:.4g} in "
            f"{res.seconds:.0f} s; "
            + "; ".join(f"{st['name']}: {st['cost']:.4g}" for st in res.starts)
        )
    elif refit:
        sec.text("refit applies to the engine model only; ignored for a model file")
    sec.data["params"] = params
    sec.data["subj"] = load_subject(model_path, n_modes, params=params, n_flex=n_flex)
    return sec


def paper_configuration(subj, **settings):
    """Whether the run is the paper's configuration (the engine and
    :data:`PAPER_CONFIGURATION`), said in one line. Data: ``paper_config``."""
    if set(settings) != set(PAPER_CONFIGURATION):  # every setting, and only those, compared
        raise ValueError(
            f"the settings of the paper's configuration are {sorted(PAPER_CONFIGURATION)}, "
            f"got {sorted(settings)}"
        )
    settings["band"] = tuple(settings["band"])
    paper_config = subj.is_engine and settings == PAPER_CONFIGURATION
    sec = Section(paper_config=paper_config)
    sec.text(
        "the paper's claims are asserted (paper's configuration)"
        if paper_config
        else "not the paper's configuration: the paper's claims are evaluated and recorded, not "
        "asserted"
    )
    return sec
