"""Every published Section 4 cell, one test id per cell; known differences at stated tolerances."""

import pytest

from zvshape_ros.shaping import paper

PUB = paper.published()


def _by_key(recs):
    return {(r["zeta"], r["use"], r["unshaped"], r["method"], r["metric"]): r for r in recs}


@pytest.fixture(scope="module")
def quick_records():
    """The cells of ``paper.reproduce(scan=False)`` (0.4 s): all but the duration scans."""
    return _by_key(paper.reproduce(scan=False)[0])


@pytest.fixture(scope="module")
def scan_records(paper_cells):
    """Every cell, the duration scans ("lower_up_to") included: the session's paper_cells."""
    return _by_key(paper_cells[0])


def _id(key):
    return "-".join(str(k) for k in key)


def _cell(key):
    """A "lower_up_to" cell needs the duration scans of ``paper_cells`` (about 5 s, once per
    run): marked slow; test_text_crossings_fig12 runs one scan in every run."""
    return pytest.param(key, id=_id(key),
                        marks=pytest.mark.slow if key[-1] == "lower_up_to" else ())


@pytest.mark.timeout(300)
@pytest.mark.parametrize("key", [_cell(k) for k in sorted(PUB, key=str)])
def test_published_cell(key, request):
    if key[-1] == "lower_up_to":
        rec = request.getfixturevalue("scan_records")[key]
    else:
        rec = request.getfixturevalue("quick_records")[key]
    value, pub = rec["value"], rec["paper"]
    metric = key[-1]
    if key in paper.KNOWN_DIFFERENCES:
        wide, reason = paper.KNOWN_DIFFERENCES[key]
        assert reason
        if metric == "sign_changes":
            assert value == 4 and pub == 6  # the documented difference, exactly
        elif metric == "lower_up_to":
            assert 0.02 < abs(value - pub) <= wide
        else:
            assert abs(value - pub) > paper.tolerance(pub)  # still a difference, else drop the entry
            assert abs(value - pub) <= wide * abs(pub)
        return
    if metric == "sign_changes":
        assert value == pub
    elif metric == "lower_up_to":
        if pub is None:
            assert value is None
        else:
            assert value == pytest.approx(pub, abs=0.02)
    else:
        assert abs(value - pub) <= paper.tolerance(pub), (value, pub)


def test_text_crossings_fig12():
    """Sec. 4.1: 'lower up to 1.23 s or 1.33 s depending on the method' (velocity, versine, 0.2)."""
    per, overall, _, _ = paper.lower_up_to(0.2, "velocity", "versine")
    assert overall == pytest.approx(1.23, abs=0.02)
    assert per["zv"] == pytest.approx(1.33, abs=0.02)


def test_negative_zv_reading_selected_by_table1():
    """Table 1 picks the 1, -2, 2 reading: the unity-magnitude one misses by a factor ~2."""
    pub = paper.TABLE1[(0.0, "displacement")]["versine"][1]
    ours = paper.xmax("zv_negative", 0.0, "displacement", "versine", unshaped_duration=0.2)
    other = paper.xmax("zv_negative_unity", 0.0, "displacement", "versine", unshaped_duration=0.2)
    assert abs(ours - pub) <= paper.tolerance(pub)
    assert abs(other - pub) > 0.3 * pub
