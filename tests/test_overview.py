"""The overview's figure table: every figure of a run linked once, relative to the page that
shows it, paper figures beside the paper's caption, the rest in a gallery."""

import re

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from avi_helpers.report import overview  # noqa: E402


def _run_with_figures(root, names, size=(8, 4)):
    (root / "figures").mkdir(parents=True)
    for n in names:
        fig, ax = plt.subplots(figsize=size, dpi=100)
        ax.plot([1, 2, 3])
        fig.savefig(root / "figures" / n)
        plt.close(fig)
    return overview.read_run(root)


def test_every_figure_is_linked_once_relative_to_its_page(tmp_path):
    names = ["fig03_force_rigid.png", "fig12_sensitivity.png", "fig_s08_design_model.png"]
    run = _run_with_figures(tmp_path / "results", names)
    (tmp_path / "results" / "html").mkdir()
    page = tmp_path / "results" / "html"
    out = overview.figure_table_html(run, page_dir=page)
    links = re.findall(r'<a href="([^"]+)">', out)
    assert sorted(links) == sorted(f"../figures/{n}" for n in names)
    for link in links:  # each resolves from the page to the file
        assert (page / link).resolve().is_file()
    # from the source notebooks' folder (JupyterLab) the same figures
    nb_dir = tmp_path / "notebooks"
    nb_dir.mkdir()
    links_nb = re.findall(r'<a href="([^"]+)">', overview.figure_table_html(run, nb_dir, False))
    assert all((nb_dir / link).resolve().is_file() for link in links_nb) and len(links_nb) == 3
    # the paper's figures stand beside their caption; ours-only figures go to the gallery
    paper_part, gallery = out.split("figures of ours with no counterpart")
    assert "fig12_sensitivity.png" in paper_part and "fig_s08_design_model.png" in gallery
    n_paper = len(overview.paper_figures())
    assert paper_part.count("<tr><td>Fig. ") == n_paper
    assert out.count("not drawn by this project") == n_paper - 2


def test_thumbnails_keep_the_aspect_and_are_drawn_at_twice_their_width(tmp_path):
    import base64
    import io

    import matplotlib.image as mpimg

    from avi_helpers.report.plotting import use_style

    use_style()  # the notebooks' style (tight bounding boxes) must not change the size
    run = _run_with_figures(tmp_path, ["fig_s01_x.png"], size=(12, 6))  # wider than 880 px
    out = overview.figure_table_html(run, page_dir=tmp_path)
    uri = re.search(r'<img src="data:image/png;base64,([^"]+)" width="(\d+)"', out)
    img = mpimg.imread(io.BytesIO(base64.b64decode(uri.group(1))))
    assert int(uri.group(2)) == overview.THUMB_PX
    src = mpimg.imread(tmp_path / "figures" / "fig_s01_x.png")  # the figure as saved
    assert src.shape[1] > 2 * overview.THUMB_PX  # so that the thumbnail is reduced
    aspect = src.shape[0] / src.shape[1]
    assert img.shape[1] == 2 * overview.THUMB_PX
    assert abs(img.shape[0] - aspect * img.shape[1]) <= 1
