"""The docs' Python snippets run as written, in order, one namespace per page (issue 30: a
snippet that imported what it never used and used what it never defined)."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / 'docs'
PAGES = sorted(page.name for page in DOCS.glob('*.md') if '```python' in page.read_text())


def snippets(page: str) -> list[str]:
    return re.findall(r'^```python\n(.*?)^```', (DOCS / page).read_text(), flags=re.S | re.M)


def test_the_pages_with_snippets_are_found() -> None:
    assert 'library.md' in PAGES and len(snippets('library.md')) == 4


@pytest.mark.parametrize('page', PAGES)
def test_snippets_run_as_written(page: str) -> None:
    namespace: dict[str, object] = {}
    for index, code in enumerate(snippets(page)):
        try:
            exec(compile(code, f'{page} snippet {index + 1}', 'exec'), namespace)
        except Exception as error:      # which snippet, for the reader fixing the page
            raise AssertionError(f'{page} snippet {index + 1} fails: {type(error).__name__}: {error}') from error
    if page == 'library.md':
        import numpy as np
        result = namespace['result']
        assert np.isfinite(result.depth).mean() > 0.5          # type: ignore[attr-defined]
        assert 'min_depth 0.3 m' in namespace['search_window'](  # type: ignore[operator]
            namespace['camera'], min_depth=0.3, max_depth=10.0).unseen
        timed = namespace['timed']
        assert timed.motion is not None and timed.motion.views     # type: ignore[attr-defined]
        assert 0.0 < timed.motion_share < 1.0 and timed.median_equivalent_baseline() > 0.5   # type: ignore[attr-defined]


def test_the_model_card_gives_the_shipped_networks_parameter_counts() -> None:
    """Issue 30: the card said 131 k for a network of 130,316."""
    from ddl_core.checkpoint import load_checkpoint
    card = (DOCS / 'model_card.md').read_text()
    weights = DOCS.parent / 'ddl_core' / 'weights'
    for name in ('ddlnet_fast.pt', 'ddlnet_fast_unguided.pt'):
        model, _ = load_checkpoint(weights / name)
        count = sum(parameter.numel() for parameter in model.parameters())
        assert f'{count:,} parameters' in card, (name, count)


def test_the_readme_is_short_and_the_docs_speak_to_users() -> None:
    """Issue 40: a README of 173 lines, and docs that read like project notes ("Short of the
    issue's goals", "this session's CPU", "Disclosed: ...")."""
    readme = (DOCS.parent / 'README.md').read_text()
    assert len(readme.splitlines()) <= 120
    for page in [DOCS.parent / 'README.md', *sorted(DOCS.glob('*.md'))]:
        text = page.read_text()
        for word in re.findall(r'\b(?:issues?|sessions?|disclosed)\b', text, flags=re.IGNORECASE):
            raise AssertionError(f'{page.name} speaks of "{word}": write for the user')
