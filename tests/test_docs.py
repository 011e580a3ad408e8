"""The repository carries its own documentation: docs/ is indexed, linked from the README, its
links resolve, and the numbers it states are the code's."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
LINK = re.compile(r"\]\(([^)\s]+)\)")


def _links(page: Path) -> list[str]:
    return [t for t in LINK.findall(page.read_text()) if not re.match(r"[a-z]+:", t)]


def _anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    return {_anchor(line.lstrip("#")) for line in page.read_text().splitlines()
            if line.startswith("#")}


def test_the_readme_points_to_docs_not_to_a_folder_outside_the_repository():
    readme = (ROOT / "README.md").read_text()
    assert "docs/README.md" in _links(ROOT / "README.md")
    assert "shared folder" not in readme and "SPEC.md" not in readme


def test_the_index_lists_every_page_of_docs():
    indexed = {t.split("#")[0] for t in _links(DOCS / "README.md")}
    pages = {p.name for p in DOCS.glob("*.md")} - {"README.md"}
    assert pages <= indexed


@pytest.mark.parametrize("page", sorted(p.name for p in DOCS.glob("*.md") if p.name != "README.md")
                         + ["../README.md"])
def test_links_of_a_page_resolve_with_their_anchors(page):
    page = (DOCS / page).resolve()
    for target in _links(page):
        path, _, anchor = target.partition("#")
        linked = (page.parent / path).resolve() if path else page
        assert linked.exists(), f"{page.name}: {target}"
        if anchor:
            assert anchor in _anchors(linked), f"{page.name}: {target}"


def test_the_numbers_the_docs_state_are_the_codes():
    from importlib import import_module

    from distortions import sampling
    from shape_grading.study import scores
    from shape_grading.study.server import app, options, recruitment, service, tokens

    # the package re-exports functions of the same names as these modules
    distance, laplacian, msdm2, saucd, spectrum, volume = (
        import_module(f"metrics.{m}") for m in ("distance", "laplacian", "msdm2", "saucd",
                                                 "spectrum", "volume"))
    text = {name: (DOCS / f"{name}.md").read_text()
            for name in ("saucd", "metrics", "distortions", "tournament", "running-a-study")}
    expected = {
        "saucd": [f"[−{laplacian.COT_CLAMP:g}, {laplacian.COT_CLAMP:g}]",
                  f"{laplacian.AREA_FLOOR:g} · mean(A)", f"{saucd.PAPER_PRUNE:g} · N",
                  f"{saucd.KNOTS[-1]:g} · k / {saucd.N_KNOTS - 1}",
                  f"{round(spectrum.DEGENERATE_ABSOLUTE / spectrum._EPS)} ε · max λ",
                  f"{round(spectrum.DEGENERATE_RELATIVE / spectrum._EPS)} ε · λ", f"{spectrum.DEFAULT_MAX_VERTICES:,}"],
        "metrics": [f"{distance.DEFAULT_SAMPLES:,} unless configured",
                    f"τ = {distance.DEFAULT_TAU:g}·D", f"grid of {volume.DEFAULT_RESOLUTION} cells",
                    f"({msdm2.FIRST_RADIUS:g} + {msdm2.RADIUS_STEP:g} i) · maxdim",
                    f"h_i = {msdm2.NEIGHBOURHOOD_FACTOR:g} r_i",
                    f"(L + C + {msdm2.STRUCTURE_WEIGHT:g} S) / {2 + msdm2.STRUCTURE_WEIGHT:g}",
                    f"Minkowski mean of order {msdm2.MINKOWSKI:g}"],
        "distortions": [f"{sampling.OVERSAMPLE}× as many"],
        "tournament": [f"{scores.AUTO_QUANTILE:.0%}".replace("%", " %") + " quantile",
                       f"{scores.RANDOM_SESSIONS} simulated coin-flip", f"fewer than "
                       f"{scores.MIN_SCREENED} sessions", f"regularization {scores.BT_ALPHA:g}",
                       f"{scores.BOOTSTRAP} bootstrap", f"over {app.MAX_BODY_BYTES // 1024} KiB",
                       f"(default {scores.MAX_CATCH_FAILURES}) catch trials"],
        "running-a-study": [f"at most {recruitment.MAX_ID_LENGTH}\n  characters",
                            f"({recruitment.CODE_LENGTH} characters",
                            f"the last {service.PROGRESS_RECENT} judgments",
                            "`, `".join(options.CATCH_KINDS[:-1])
                            + f"` or `{options.CATCH_KINDS[-1]}`",
                            f"`--max-catch-failures K` (default {scores.MAX_CATCH_FAILURES})",
                            f"(default {options.MAX_NEW_SUBJECTS_PER_MINUTE}; 0: no limit)",
                            f"(default {options.ABANDON_AFTER_MINUTES:g})",
                            f"(default {options.MIN_SCREEN_WIDTH}: two candidates",
                            f"its {tokens.PER_SUBJECT} newest tokens",
                            f"unused for {tokens.IDLE_DAYS} days"],
    }
    for page, needles in expected.items():
        for needle in needles:
            assert needle in text[page], f"{page}.md should say {needle!r}"
